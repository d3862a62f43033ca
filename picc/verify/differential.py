"""picc against SPIN, property by property, on many specs at once.

:func:`compare_batch` exports several instances into one Promela file (each
model's globals and proctypes prefixed ``M<k>_``; the global ``sel``, read
by pan from the environment variable ``PICC_MODEL``, says which one ``init``
runs), builds pan once, and checks every property of every model in a run of
its own.  A disagreement is a :class:`Mismatch`: a verdict that differs, or a
SPIN trail that is not a path of picc's model ending where the property
fails (:mod:`picc.verify.trail`).  Used by ``tests/verify/test_spin.py``,
``tests/verify/test_differential.py`` and ``bench/bench_differential.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
from dataclasses import dataclass, field, replace
from typing import Any

from picc.runtime.ir import ProgramTable
from picc.verify.explore import Options
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.promela import default_pool, export_promela
from picc.verify.run import properties_for, run_verify
from picc.verify.spin import PROPERTY_RUNS, SpinResult, build_pan, run_pan
from picc.verify.trail import accepts_trail, trail_semantics

SAFETY = ["no_deadlock", "exclusive_cooperation", "no_orphan_message"]

# the export's global names (see picc/verify/promela.py), renamed per model
_GLOBALS = ("NV", "NSIG", "NPOOL", "pool", "bq", "dead", "nfresh", "started", "nout", "nserv",
            "role", "mode", "ldr", "joinpick", "committed", "latch",
            "latch_clear", "Auto", "Svc_join", "Svc_any", "Watch", "NCH", "peer", "crashed",
            "moved", "Crash")
_POOL = re.compile(r"assertion violated \((M\d+_)?nfresh\[me\]<\d+\)")
_NAME = re.compile(r"\b(?:" + "|".join(_GLOBALS) + r"|lv_\w+|B_\w+|bc_\w+|inb\d+)\b")


@dataclass
class Mismatch:
    prop: str
    picc: bool | None
    spin: str                  # SPIN's error kind, "" for none
    detail: str = ""


@dataclass
class Outcome:
    name: str
    picc: dict[str, bool | None] = field(default_factory=dict)
    spin: dict[str, SpinResult] = field(default_factory=dict)
    mismatches: list[Mismatch] = field(default_factory=list)
    skipped: str = ""          # why it was not compared (a state space over the caps)
    # CPU seconds by phase (children's CPU for spin, the compiler, pan; the
    # process's own for picc): "build" (a batch's build, on its first
    # outcome), "picc", "pan", "trail"
    cpu: dict[str, float] = field(default_factory=dict)
    picc_states: int = 0


def _cpu(children: bool) -> float:
    t = os.times()
    return t.children_user + t.children_system if children else t.user + t.system


def _prefixed(text: str, k: int) -> str:
    """The model's text with its globals prefixed (string literals untouched)
    and its ``init`` turned into ``M<k>_init``."""
    parts = text.split('"')
    for i in range(0, len(parts), 2):
        parts[i] = _NAME.sub(lambda m: f"M{k}_{m.group(0)}", parts[i])
    out = '"'.join(parts)
    out = re.sub(r"^  c_code \{.*\};\n", "", out, flags=re.MULTILINE)
    out = re.sub(r"^byte chk = .*\n", "", out, flags=re.MULTILINE)
    # SPIN numbers the channels of every model in the file together
    out = re.sub(r"^#define (M\d+_NCH) .*$", r"#define \1 256", out, flags=re.MULTILINE)
    return out.replace("\ninit {", f"\nproctype M{k}_init() {{")


def batch_model(models: list[str]) -> str:
    """One Promela file holding every model; ``PICC_MODEL`` picks the one run."""
    out = ["#ifndef SEL", "#define SEL 0", "#endif",
           "byte chk = 3;  /* which assertions are checked (PICC_CHECK) */",
           "byte sel = SEL;  /* which model runs (PICC_MODEL) */"]
    for k, m in enumerate(models):
        out.append(_prefixed(m, k))
    arms = " ".join(f":: sel == {k} -> run M{k}_init()" for k in range(len(models)))
    out.append("init {")
    out.append('  c_code { if (getenv("PICC_CHECK")) now.chk = atoi(getenv("PICC_CHECK")); '
               'if (getenv("PICC_MODEL")) now.sel = atoi(getenv("PICC_MODEL")); };')
    out.append(f"  if {arms} fi")
    out.append("}")
    return "\n".join(out) + "\n"


def _trail(workdir: str, k: int, timeout: float) -> list[str]:
    proc = subprocess.run(["spin", f"-DSEL={k}", "-t", "model.pml"], cwd=workdir,
                          capture_output=True, text=True, timeout=timeout, check=False)
    return [line.strip()[3:] for line in proc.stdout.splitlines()
            if line.strip().startswith("@E ")]


def channels_needed(table: ProgramTable, inst: Instance) -> int:
    """How many SPIN channels a model's export declares (SPIN allows 255 in all):
    the pool of fresh names, an inbox per vehicle and one dead channel."""
    return default_pool(table, inst) + len(inst.vehicles) + 2


Item = tuple[str, ProgramTable, Instance] | tuple[str, ProgramTable, Instance, frozenset[str]]


def _faults(item: Item) -> frozenset[str]:
    return item[3] if len(item) > 3 else frozenset()  # type: ignore[misc]


def compare_batch(items: list[Item], workdir: str, *,
                  timeout: float = 120.0, props: list[str] | None = None,
                  hash_bits: int = 18, options: Options | None = None,
                  memlim_mb: int = 1024, depth: int = 20_000, cpu_s: int | None = None,
                  cc: str | None = None, optimise: bool = False) -> list[Outcome]:
    """Verify each (name, table, instance[, faults]) with picc and with SPIN,
    per property: ``props`` (default: the safety properties, and
    no_stuck_thread for a spec that has it -- one with timeouts or faults).
    An instance whose state space is over the caps (picc's ``options.max_states``,
    SPIN's ``memlim_mb``, ``depth``, ``cpu_s`` of CPU or ``timeout`` for a pan
    run) is skipped, and says so.  ``cc`` and ``optimise`` say how pan is
    built (see :func:`picc.verify.spin.build_pan`; by default quickly)."""
    if len(items) > 1 and sum(channels_needed(it[1], it[2]) for it in items) > 240:
        # SPIN has 255 channels in all: split the batch
        half = len(items) // 2
        kw: dict[str, Any] = {"timeout": timeout, "props": props, "hash_bits": hash_bits,
                              "options": options, "memlim_mb": memlim_mb, "depth": depth,
                              "cpu_s": cpu_s, "cc": cc, "optimise": optimise}
        return (compare_batch(items[:half], workdir, **kw)
                + compare_batch(items[half:], workdir, **kw))
    models = [export_promela(it[1], it[2], faults=_faults(it)) for it in items]
    os.makedirs(workdir, exist_ok=True)
    c0 = _cpu(True)
    times = build_pan(batch_model(models), workdir, timeout=max(timeout, 600.0), optimise=optimise,
                      memlim_mb=memlim_mb, vectorsz=65536 * max(1, len(models) // 8), cc=cc)
    build_cpu = _cpu(True) - c0
    outcomes: list[Outcome] = []
    for k, item in enumerate(items):
        name, table, inst = item[0], item[1], item[2]
        faults = _faults(item)
        model = Model(table)
        known = [p.name for p in properties_for(model, inst, "", None, None, faults)]
        these = [p for p in (props or SAFETY + ["no_stuck_thread"]) if p in known]
        c0 = _cpu(False)
        report = run_verify(table, inst, properties_for(model, inst, "", None, these, faults),
                            replace(options or Options(), faults=faults), name)
        oc = Outcome(name, {v.name: v.holds for v in report.verdicts},
                     picc_states=report.result.states)
        oc.cpu = {"build": 0.0 if outcomes else build_cpu, "picc": _cpu(False) - c0,
                  "pan": 0.0, "trail": 0.0}
        outcomes.append(oc)
        if any(h is None for h in oc.picc.values()):
            oc.skipped = f"picc: over {report.result.states} states"
            continue
        for prop in these:
            check, flags = PROPERTY_RUNS[prop]
            c0 = _cpu(True)
            r = run_pan(workdir, check=check, flags=flags, timeout=timeout,
                        hash_bits=hash_bits, build=times, env={"PICC_MODEL": str(k)},
                        depth=depth, cpu_s=cpu_s)
            oc.cpu["pan"] += _cpu(True) - c0
            oc.spin[prop] = r
            held = oc.picc.get(prop)
            if r.kind in ("out of memory", "timeout", "depth limit") and r.errors <= 0:
                # SPIN's search did not finish (and found nothing): no verdict,
                # and the other properties' searches are as large
                oc.skipped = f"SPIN: {r.kind} on {prop}"
                break
            if r.kind == "too many processes":
                oc.skipped = f"SPIN: too many processes on {prop}"
                break
            if r.errors > 0 and _POOL.search(r.output):
                # the export's pool of fresh names is finite and never reused
                # (a timed replication making a name each time runs out): no verdict
                oc.skipped = f"SPIN: pool of fresh names exhausted on {prop}"
                break
            if r.errors < 0:
                oc.mismatches.append(Mismatch(prop, held, r.kind or "no verdict",
                                              r.output[-800:]))
                continue
            if (r.errors == 0) != bool(held):
                oc.mismatches.append(Mismatch(prop, held, r.kind or "no error"))
                continue
            if r.errors:
                want = {"no_deadlock": ("invalid end state",),
                        "no_stuck_thread": ("invalid end state", "assertion")}.get(
                            prop, ("assertion",))
                if r.kind not in want:
                    oc.mismatches.append(Mismatch(prop, held, r.kind, r.output[-800:]))
                    continue
                c0, c1 = _cpu(True), _cpu(False)
                events = _trail(workdir, k, timeout)
                r.events = events
                check_ = accepts_trail(trail_semantics(model, inst, "rule", faults), events, prop)
                oc.cpu["trail"] += _cpu(True) - c0 + _cpu(False) - c1
                if not check_.accepted:
                    oc.mismatches.append(Mismatch(prop, held, r.kind,
                                                  "trail: " + check_.reason))
    return outcomes


REDUCTIONS: dict[str, Options] = {
    "default": Options(),
    "no-por": Options(por=False),
    "no-symmetry": Options(symmetry=False),
    "neither": Options(por=False, symmetry=False),
}


def compare_reductions(table: ProgramTable, inst: Instance, faults: frozenset[str] = frozenset(),
                       *, max_states: int = 20_000, name: str = "spec"
                       ) -> tuple[dict[str, dict[str, bool | None]], list[str]]:
    """Verify one instance with every combination of the reductions
    (:data:`REDUCTIONS`: partial-order reduction and symmetry on or off) and
    compare the verdicts property by property: a reduction must not change
    one.  Returns the verdicts per combination and the disagreements (a
    combination over ``max_states`` states has no verdict and is left out)."""
    model = Model(table)
    props = properties_for(model, inst, "", None, None, faults)
    out: dict[str, dict[str, bool | None]] = {}
    for label, opts in REDUCTIONS.items():
        report = run_verify(table, inst, props, replace(opts, faults=faults, max_states=max_states),
                            name)
        out[label] = {v.name: v.holds for v in report.verdicts}
    base = out["default"]
    bad = [f"{p}: default {base[p]}, {label} {got[p]}"
           for label, got in out.items() for p in base
           if base[p] is not None and got.get(p) is not None and got[p] != base[p]]
    return out, bad


__all__ = ["REDUCTIONS", "SAFETY", "Item", "Mismatch", "Outcome", "batch_model",
           "channels_needed", "compare_batch", "compare_reductions"]
