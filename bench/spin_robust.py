"""SPIN against picc on the robust protocol's join (docs/robust.md, "SPIN's
cross-check"): ``python bench/spin_robust.py [--only NAME[,NAME]] [--cpu S]``.

With the joiner's three attempts SPIN's pan does not finish even
``Follower, Joiner`` (over 10 million states); the runs below take
``examples/platoon/robust.pi`` with the joiner asking once -- its last
attempt, with its timeout, the follower's whole session and every abort
kept (the spec's one line ``Joiner = (new x)(Ask3(x))`` made ``Ask1``) --
and compare every property (picc.verify.differential: a pan run per
property, trails matched on a violation), printing per run picc's and
SPIN's verdicts, SPIN's states and the CPU of each side.  pan is built with
gcc -O0 (-O2 took 106 s of CPU to build the join's pan, -O0 8 s).  A run whose pan exceeds ``--cpu`` seconds of CPU is reported as
unknown.  Exit 1 if any disagreed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from picc.diagnostics import Diagnostics
from picc.verify.differential import compare_batch
from picc.verify.instance import assume_never, parse_instance
from picc.verify.run import load_table
from picc.verify.spin import available

ROBUST = os.path.join(ROOT, "examples", "platoon", "robust.pi")
ASK = "    Joiner         = (new x)(Ask3(x))\n"
NEVER = "leave_wanted,leader_lost"

# name, joiner's attempts, instance, faults, --assume-never
RUNS = [
    ("join-loss", 1, "Follower, Joiner", "loss", NEVER),
    ("join-crash", 1, "Follower, Joiner", "crash", NEVER),
    ("join-loss-leave", 1, "Follower, Joiner", "loss", ""),
    ("leader-join-loss", 1, "Leader, Follower, Joiner", "loss", NEVER),
    ("join3-loss", 3, "Follower, Joiner", "loss", NEVER),
]


def variant(attempts: int, d: str) -> str:
    with open(ROBUST, encoding="utf-8") as f:
        text = f.read()
    if attempts == 3:
        return ROBUST
    if text.count(ASK) != 1:
        raise SystemExit("robust.pi's Joiner changed: update ASK in bench/spin_robust.py")
    path = os.path.join(d, f"robust_ask{attempts}.pi")
    with open(path, "w", encoding="utf-8") as f:
        f.write(text.replace(ASK, ASK.replace("Ask3", f"Ask{attempts}")))
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated run names (default: all)")
    ap.add_argument("--cpu", type=int, default=600, help="CPU seconds per pan run")
    args = ap.parse_args()
    if not available():
        print("spin or gcc is not installed")
        return 2
    only = set(args.only.split(",")) if args.only else None
    bad = 0
    for name, attempts, instance, faults, never in RUNS:
        if only is not None and name not in only:
            continue
        with tempfile.TemporaryDirectory() as d:
            path = variant(attempts, d)
            table, _ = load_table(path, Diagnostics())
            assert table is not None
            inst = parse_instance(instance)
            if never:
                inst = assume_never(inst, table, never)
            t0 = time.perf_counter()
            before = os.times()
            (oc,) = compare_batch([(path, table, inst, frozenset(faults.split(",")))],
                                  os.path.join(d, "pan"), timeout=20 * args.cpu,
                                  memlim_mb=4096, depth=1_000_000, cpu_s=args.cpu,
                                  hash_bits=24, cc="gcc")
            after = os.times()
        child = after.children_user + after.children_system - (
            before.children_user + before.children_system)
        print(f"{name}: robust.pi, joiner asking {attempts}x, {instance!r} --faults {faults}"
              + (f" --assume-never {never}" if never else "")
              + f"  ({time.perf_counter() - t0:.0f} s wall; picc {oc.picc_states:,} states,"
              f" {oc.cpu.get('picc', 0):.1f} s"
              f" CPU, SPIN {child:.1f} s CPU: build {oc.cpu.get('build', 0):.1f} s)")
        for prop, held in oc.picc.items():
            r = oc.spin.get(prop)
            spin = ("not run" if r is None else
                    f"{'fails' if r.errors > 0 else 'holds' if r.errors == 0 else 'no verdict'}"
                    f" ({r.kind + ', ' if r.kind else ''}{r.states:,} states)")
            print(f"  {prop:24s} picc {'holds' if held else 'fails' if held is False else '?'}"
                  f"   SPIN {spin}")
        if oc.skipped:
            print(f"  unknown: {oc.skipped}")
        for m in oc.mismatches:
            bad += 1
            print(f"  DISAGREEMENT {m.prop}: picc {m.picc}, SPIN {m.spin} {m.detail[:300]}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
