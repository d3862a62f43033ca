"""Run SPIN on an exported model: ``spin -a``, compile ``pan`` with gcc, run it.

Used by the agreement tests and ``bench/bench_verify.py``; needs ``spin`` and
``gcc`` on the path (:func:`available` says whether they are).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass

from picc.verify.promela import PAN_FLAGS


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

    @property
    def total_s(self) -> float:
        return self.spin_s + self.gcc_s + self.pan_s


def available() -> bool:
    return shutil.which("spin") is not None and shutil.which("gcc") is not None


def run_spin(model: str, workdir: str, *, timeout: float = 600.0, optimise: bool = True,
             memlim_mb: int = 2048) -> SpinResult:
    """Check ``model``; ``optimise`` compiles pan with -O2 (else -O0: faster to
    build); pan stops at ``memlim_mb`` of memory (reported as out of memory)."""
    os.makedirs(workdir, exist_ok=True)
    path = os.path.join(workdir, "model.pml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(model)
    t0 = time.perf_counter()
    subprocess.run(["spin", "-a", "model.pml"], cwd=workdir, check=True, capture_output=True,
                   timeout=timeout)
    t1 = time.perf_counter()
    flags = [f for f in PAN_FLAGS if not f.startswith("-DMEMLIM")] + [f"-DMEMLIM={memlim_mb}"]
    subprocess.run(["gcc", "-O2" if optimise else "-O0", *flags, "-o", "pan", "pan.c"], cwd=workdir, check=True,
                   capture_output=True, timeout=timeout)
    t2 = time.perf_counter()
    proc = subprocess.run(["./pan", "-m10000000", "-w24"], cwd=workdir, capture_output=True,
                          text=True, timeout=timeout, check=False)
    t3 = time.perf_counter()
    out = proc.stdout + proc.stderr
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
    ms = re.search(r"(\d+) states, stored", out)
    mt = re.search(r"(\d+) transitions", out)
    return SpinResult(errors, kind, int(ms.group(1)) if ms else 0, int(mt.group(1)) if mt else 0,
                      t1 - t0, t2 - t1, t3 - t2, out)
