"""The robust protocol's verification (docs/robust.md, "What the verifier
proves"): each instance of the table below through ``picc verify`` in a
process of its own, with its states, transitions, CPU time, peak memory and
verdicts; with ``--spin``, each instance that has a SPIN budget also exported
(``picc export --promela``) and checked by SPIN, one pan per property, and
the verdicts compared.

    .venv/bin/python bench/verify_robust.py [--only NAME[,NAME]] [--spin]
        [--spin-cpu S] [--max-states N] [--json FILE]

Exit status 1 when a property the table expects to hold does not, when the
paper's protocol does not fail under loss, or when SPIN disagrees.  The
instances with two joiners and a leader take minutes; the issue's instance
(``join-big-kept``: a leader, two followers, two joiners) some 35 million
states, hence the default bound of 40 million; with takeovers allowed
(``join-big-faults``) it does not finish within it and is reported as unknown.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ROBUST = "examples/platoon/robust.pi"
PAPER = "examples/platoon/platoon.pi"
REQUIRED = ("no_deadlock", "exclusive_cooperation", "no_orphan_message", "no_stuck_thread")

# name, spec, instance, faults, --assume-never, expected (None: every REQUIRED
# property holds; else the property that must fail), SPIN's budget (None: too
# big for SPIN, see docs/robust.md)
RUNS: list[tuple[str, str, str, str, str, str | None, bool]] = [
    ("join", ROBUST, "Follower, Joiner", "", "", None, False),
    ("join-faults", ROBUST, "Follower, Joiner", "loss,crash", "", None, False),
    ("join2-faults", ROBUST, "Follower, Joiner x2", "loss,crash", "leave_wanted", None, False),
    ("join-leader-faults", ROBUST, "Leader, Follower, Joiner", "loss,crash", "leave_wanted",
     None, False),
    # a join, a leave and a handover at once, with a leader: nothing assumed
    ("join-leader-all", ROBUST, "Leader, Follower, Joiner", "loss,crash", "", None, False),
    ("join2-leader-faults", ROBUST, "Leader, Follower, Joiner x2", "loss,crash", "leave_wanted",
     None, False),
    ("join-2f-faults", ROBUST, "Leader, Follower x2, Joiner", "loss,crash", "leave_wanted",
     None, False),
    ("join-big-faults", ROBUST, "Leader, Follower x2, Joiner x2", "loss,crash", "leave_wanted",
     None, False),
    # the same instances with no follower losing its leader either (no takeover)
    ("join-leader-kept", ROBUST, "Leader, Follower, Joiner", "loss,crash",
     "leave_wanted,leader_lost", None, False),
    ("join-2f-kept", ROBUST, "Leader, Follower x2, Joiner", "loss,crash",
     "leave_wanted,leader_lost", None, False),
    ("join2-leader-kept", ROBUST, "Leader, Follower, Joiner x2", "loss,crash",
     "leave_wanted,leader_lost", None, False),
    ("join-big-kept", ROBUST, "Leader, Follower x2, Joiner x2", "loss,crash",
     "leave_wanted,leader_lost", None, False),
    ("leave", ROBUST, "Leader, Follower x2", "", "", None, False),
    ("leave-faults", ROBUST, "Leader, Follower x2", "loss,crash", "", None, False),
    ("leave-small", ROBUST, "Leader, Follower", "", "", None, True),
    ("leave-small-loss", ROBUST, "Leader, Follower", "loss", "", None, True),
    ("leave-small-crash", ROBUST, "Leader, Follower", "crash", "", None, True),
    ("paper-loss", PAPER, "Leader, Follower x2, Joiner", "loss", "", "no_stuck_thread", False),
    ("paper-small-loss", PAPER, "Leader, Follower, Joiner", "loss", "", "no_stuck_thread", True),
]


def picc_verify(spec: str, instance: str, faults: str, never: str, max_states: int
                ) -> dict[str, Any]:
    args = [sys.executable, "-m", "picc", "verify", spec, "--instance", instance, "--json",
            "--max-states", str(max_states)]
    if faults:
        args += ["--faults", faults]
    if never:
        args += ["--assume-never", never]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    run = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, check=False)
    cpu = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before
    if run.returncode not in (0, 1, 2) or not run.stdout.startswith("{"):
        raise SystemExit(f"picc verify failed: {run.stderr[-2000:]}")
    out = json.loads(run.stdout)
    out["cpu_s"] = cpu
    return out


def spin_verdicts(spec: str, instance: str, faults: str, never: str, cpu_s: int
                  ) -> dict[str, str]:
    from picc.diagnostics import Diagnostics
    from picc.verify.instance import assume_never, parse_instance
    from picc.verify.promela import export_promela
    from picc.verify.run import load_table
    from picc.verify.spin import PROPERTY_RUNS, build_pan, run_pan
    table, _ = load_table(str(ROOT / spec), Diagnostics())
    assert table is not None
    inst = parse_instance(instance)
    if never:
        inst = assume_never(inst, table, never)
    fs = frozenset(f for f in faults.split(",") if f)
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as work:
        build = build_pan(export_promela(table, inst, faults=fs), work)
        for name in REQUIRED:
            check, flags = PROPERTY_RUNS[name]
            r = run_pan(work, check=check, flags=flags, build=build, cpu_s=cpu_s,
                        timeout=10 * cpu_s)
            if r.kind in ("timeout", "out of memory", "depth limit"):
                out[name] = f"unknown ({r.kind}, {r.states} states)"
            else:
                out[name] = ("fails" if r.errors else "holds") + f" ({r.states} states)"
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated run names (default: all)")
    ap.add_argument("--spin", action="store_true", help="cross-check with SPIN where budgeted")
    ap.add_argument("--spin-cpu", type=int, default=300, help="CPU seconds per pan run")
    ap.add_argument("--max-states", type=int, default=40_000_000)
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    only = set(args.only.split(",")) if args.only else None
    bad = 0
    rows = []
    for name, spec, instance, faults, never, fails, spin in RUNS:
        if only is not None and name not in only:
            continue
        t0 = time.perf_counter()
        out = picc_verify(spec, instance, faults, never, args.max_states)
        verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
        want = dict.fromkeys(REQUIRED, "holds")
        if fails:
            ok = verdicts.get(fails) == "fails"
        else:
            ok = {k: verdicts.get(k) for k in REQUIRED} == want
        row: dict[str, Any] = {
            "name": name, "spec": spec, "instance": instance, "faults": faults,
            "assume_never": never, "states": out["states"], "transitions": out["transitions"],
            "complete": out["complete"], "cpu_s": round(out["cpu_s"], 1),
            "wall_s": round(time.perf_counter() - t0, 1), "max_rss_mb": out["max_rss_mb"],
            "verdicts": verdicts, "as_expected": ok}
        if args.spin and spin:
            row["spin"] = spin_verdicts(spec, instance, faults, never, args.spin_cpu)
            agree = all(row["spin"][k].split()[0] in (verdicts[k], "unknown") for k in REQUIRED)
            row["spin_agrees"] = agree
            bad += not agree
        bad += not ok and out["complete"]
        rows.append(row)
        shown = ", ".join(f"{k} {verdicts.get(k, '-')}" for k in REQUIRED)
        print(f"{name:20} {instance:32} {faults or '-':10} {never or '-':24} "
              f"{out['states']:>9} states {row['cpu_s']:>7.1f} s CPU "
              f"{out['max_rss_mb']:>6.0f} MB  {'' if out['complete'] else '(incomplete) '}"
              f"{shown}  {'ok' if ok else 'NOT AS EXPECTED'}", flush=True)
        if "spin" in row:
            print(f"{'':20} SPIN: " + ", ".join(f"{k} {v}" for k, v in row["spin"].items())
                  + ("" if row["spin_agrees"] else "  DISAGREES"), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
