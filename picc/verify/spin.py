"""Run SPIN on an exported model: ``spin -a``, compile ``pan`` with gcc, run it.

Used by the agreement tests and ``bench/bench_verify.py``; needs ``spin`` and
``gcc`` on the path (:func:`available` says whether they are).
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field

from picc.verify.promela import CHECK_EXCLUSIVE, CHECK_ORPHAN, CHECK_STUCK, PAN_FLAGS


@dataclass
class SpinResult:
    errors: int
    kind: str                 # "", "assertion", "invalid end state", "out of memory", ...
    states: int
    transitions: int
    spin_s: float
    gcc_s: float
    pan_s: float
    output: str
    events: list[str] = field(default_factory=list)

    @property
    def total_s(self) -> float:
        return self.spin_s + self.gcc_s + self.pan_s


def available() -> bool:
    return shutil.which("spin") is not None and shutil.which("gcc") is not None


def _parse(out: str, times: tuple[float, float, float]) -> SpinResult:
    m = re.search(r"errors: (\d+)", out)
    errors = int(m.group(1)) if m else -1
    kind = ""
    hit = re.search(r"pan:\d+: (assertion violated|invalid end state|out of memory)", out)
    if hit:
        kind = {"assertion violated": "assertion"}.get(hit.group(1), hit.group(1))
    elif "out of memory" in out or "reached -DMEMLIM bound" in out:
        kind = "out of memory"
    elif "max search depth too small" in out:
        kind = "depth limit"
    elif "VECTORSZ" in out and "too small" in out:
        kind = "state vector too large"
    if "too many processes" in out:
        # SPIN's 255 processes (one that ends is freed only once every later
        # one has): a bound of the export, not an error of the spec
        kind = "too many processes"
    ms = re.search(r"(\d+) states, stored", out)
    mt = re.search(r"(\d+) transitions", out)
    return SpinResult(errors, kind, int(ms.group(1)) if ms else 0, int(mt.group(1)) if mt else 0,
                      times[0], times[1], times[2], out)


def build_pan(model: str, workdir: str, *, timeout: float = 600.0, optimise: bool = True,
              memlim_mb: int = 2048, vectorsz: int | None = None,
              cc: str | None = None) -> tuple[float, float]:
    """Write ``model`` to ``workdir/model.pml``, run ``spin -a`` and compile
    ``pan`` with ``cc``: gcc -O2 with ``optimise``; else (faster to build)
    ``"tcc"``, the Tiny C Compiler, when it is installed (it optimises
    nothing and builds pan in a twentieth to a fortieth of gcc -O0's time:
    0.02 s against 0.8 s of CPU for a small generated spec, 0.4 s against
    8.3 s for robust.pi's join), else gcc -O0.  pan stops at ``memlim_mb``
    of memory.  Returns the seconds of spin and of the compiler."""
    if cc is None:
        cc = "tcc" if not optimise and shutil.which("tcc") else "gcc"
    os.makedirs(workdir, exist_ok=True)
    path = os.path.join(workdir, "model.pml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(model)
    t0 = time.perf_counter()
    subprocess.run(["spin", "-a", "model.pml"], cwd=workdir, check=True, capture_output=True,
                   timeout=timeout)
    t1 = time.perf_counter()
    flags = [f for f in PAN_FLAGS if not f.startswith("-DMEMLIM")] + [f"-DMEMLIM={memlim_mb}"]
    if vectorsz is not None:
        flags = [f for f in flags if not f.startswith("-DVECTORSZ")] + [f"-DVECTORSZ={vectorsz}"]
    if "} unless {" in model:
        # a crash ends a vehicle's processes by ``unless`` escapes, which SPIN's
        # partial-order reduction does not promise to respect
        flags.append("-DNOREDUCE")
    opt = [] if cc == "tcc" else ["-O2" if optimise else "-O0"]
    subprocess.run([cc, *opt, *flags, "-o", "pan", "pan.c"],
                   cwd=workdir, check=True, capture_output=True, timeout=timeout)
    return t1 - t0, time.perf_counter() - t1


def run_pan(workdir: str, *, check: int | None = None, flags: tuple[str, ...] = (),
            timeout: float = 600.0, hash_bits: int = 24,
            build: tuple[float, float] = (0.0, 0.0), env: dict[str, str] | None = None,
            depth: int = 1_000_000, cpu_s: int | None = None) -> SpinResult:
    """Run a built ``pan``; ``check`` sets the model's ``chk`` (which of its
    assertions are checked, see :mod:`picc.verify.promela`); ``depth`` is
    pan's search depth (its stack is allocated up front: a million steps
    cost 30 ms of CPU per run, ten thousand almost nothing); ``cpu_s`` stops
    it after that many seconds of CPU (kind "timeout"), a bound that does not
    depend on how busy the machine is, as ``timeout`` (wall time) does."""
    env = dict(os.environ, **(env or {}))
    if check is not None:
        env["PICC_CHECK"] = str(check)
    for old in os.listdir(workdir):
        if old.endswith(".trail"):
            os.remove(os.path.join(workdir, old))
    t0 = time.perf_counter()

    def limit() -> None:
        if cpu_s is not None:
            resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s))

    try:
        proc = subprocess.run(["./pan", f"-m{depth}", f"-w{hash_bits}", *flags], cwd=workdir,
                              capture_output=True, text=True, timeout=timeout, check=False,
                              env=env, preexec_fn=limit if cpu_s is not None else None)
        out = proc.stdout + proc.stderr
        if proc.returncode in (-signal.SIGXCPU, -signal.SIGKILL):
            out = "pan: timed out"
    except subprocess.TimeoutExpired:
        out = "pan: timed out"
    res = _parse(out, (build[0], build[1], time.perf_counter() - t0))
    if out == "pan: timed out":
        res.kind = "timeout"
    return res


def run_spin(model: str, workdir: str, *, timeout: float = 600.0, optimise: bool = True,
             memlim_mb: int = 2048) -> SpinResult:
    """Check ``model`` for every error at once (the first one found stops it)."""
    times = build_pan(model, workdir, timeout=timeout, optimise=optimise, memlim_mb=memlim_mb)
    return run_pan(workdir, timeout=timeout, build=times)


# per property: the model's chk bits and pan's flags (-E: no invalid end states)
PROPERTY_RUNS = {
    "no_deadlock": (0, ()),
    "exclusive_cooperation": (CHECK_EXCLUSIVE, ("-E",)),
    "no_orphan_message": (CHECK_ORPHAN, ("-E",)),
    # waiting for ever: a terminal state with a blocked thread, or a lost offer
    "no_stuck_thread": (CHECK_STUCK, ()),
}


def check_properties(model: str, workdir: str, names: list[str] | None = None, *,
                     timeout: float = 300.0, optimise: bool = False, hash_bits: int = 20,
                     memlim_mb: int = 2048) -> dict[str, SpinResult]:
    """Build pan once and check each property in a run of its own: a deadlock
    is SPIN's invalid end state (no assertion checked), the others are the
    model's assertions for that property alone (invalid end states ignored).
    A failing run's trail is kept in ``SpinResult.events`` (its ``@E`` lines,
    see :func:`trail_events`)."""
    times = build_pan(model, workdir, timeout=timeout, optimise=optimise, memlim_mb=memlim_mb)
    out: dict[str, SpinResult] = {}
    for name in names or list(PROPERTY_RUNS):
        check, flags = PROPERTY_RUNS[name]
        res = run_pan(workdir, check=check, flags=flags, timeout=timeout, hash_bits=hash_bits,
                      build=times)
        if res.errors > 0:
            res.events = trail_events(workdir, timeout=timeout)
        out[name] = res
    return out


def trail_events(workdir: str, *, timeout: float = 120.0) -> list[str]:
    """The ``@E`` lines (the model's printed π events) of SPIN's replay of the
    trail pan wrote in ``workdir``."""
    proc = subprocess.run(["spin", "-t", "model.pml"], cwd=workdir, capture_output=True,
                          text=True, timeout=timeout, check=False)
    return [line.strip()[3:] for line in proc.stdout.splitlines()
            if line.strip().startswith("@E ")]
