"""States per second for picc verify and for SPIN on the same exported instances.

For k = 1..K joiners: ``Leader, Follower xk, Joiner@2, ..., Joiner@(k+1)`` —
each joiner's join rule picks a different follower, as in the paper's
experiment (four joiners, a five-vehicle platoon) — on the paper's protocol
(``examples/platoon/platoon.pi``, the corrected transcription: with distinct
picks it verifies clean) and on the locked correction
``examples/platoon/platoon_locked.pi``.  Each instance runs

* ``picc verify`` with symmetry and partial-order reduction, and without
  (``--no-symmetry --no-por``), each in its own process (time, peak RSS);
* SPIN on ``picc export --promela`` of the instance: ``spin -a``, ``gcc``,
  ``pan`` (the total counts all three).

Runs are capped (``--max-states``, ``--timeout``); a capped run prints
``>N``.  Usage: ``python bench/bench_verify.py [--joiners K] [--spec FILE]...``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from picc.diagnostics import Diagnostics
from picc.verify.instance import parse_instance
from picc.verify.promela import export_promela
from picc.verify.run import load_table
from picc.verify.spin import available, run_spin


def instance(k: int) -> str:
    return f"Leader, Follower x{k}, " + ", ".join(f"Joiner@{i + 2}" for i in range(k))


def run_picc(spec: str, inst: str, reduced: bool, max_states: int, timeout: float
             ) -> dict[str, object]:
    cmd = [sys.executable, "-m", "picc", "verify", spec, "--instance", inst, "--json",
           "--max-states", str(max_states)]
    if not reduced:
        cmd += ["--no-symmetry", "--no-por"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False,
                              cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"timeout": True, "seconds": timeout}
    wall = time.perf_counter() - t0
    data = json.loads(proc.stdout)
    data["wall"] = wall
    data["rss_child_mb"] = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
    return data


def fmt_states(n: object, complete: bool) -> str:
    return f"{n}" if complete else f">{n}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--joiners", type=int, default=4)
    ap.add_argument("--spec", action="append", default=None,
                    help="spec to measure (repeatable; default: platoon.pi and platoon_locked.pi)")
    ap.add_argument("--max-states", type=int, default=3_000_000)
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--spin-memlim", type=int, default=2048, metavar="MB",
                    help="memory bound for pan (default 2048 MB)")
    ap.add_argument("--unreduced-up-to", type=int, default=1,
                    help="run picc without reductions for k up to this (default 1)")
    args = ap.parse_args()
    specs = args.spec or [os.path.join(ROOT, "examples", "platoon", n)
                          for n in ("platoon.pi", "platoon_locked.pi")]
    for spec in specs:
        bench_spec(spec, args)


def bench_spec(spec: str, args: argparse.Namespace) -> None:
    table, _ = load_table(spec, Diagnostics())
    assert table is not None
    print(f"spec {os.path.relpath(spec, ROOT)}; caps: {args.max_states} states, "
          f"{args.timeout:.0f} s per run, pan {args.spin_memlim} MB")
    print(f"{'k':>2} {'tool':<16} {'states':>10} {'trans':>10} {'time s':>8} {'states/s':>9} "
          f"{'MB':>6}  verdict")
    largest_both: tuple[int, float, float] | None = None
    for k in range(1, args.joiners + 1):
        inst = instance(k)
        print(f"-- k={k}: {inst}")
        picc_total = None
        for reduced in (True, False):
            if not reduced and k > args.unreduced_up_to:
                continue
            d = run_picc(spec, inst, reduced, args.max_states, args.timeout)
            name = "picc sym+por" if reduced else "picc no-reduct."
            if d.get("timeout"):
                print(f"{k:>2} {name:<16} {'timeout':>10}")
                continue
            ok = all(p["verdict"] == "holds" for p in d["properties"])
            complete = bool(d["complete"])
            secs = float(d["wall"])
            rate = int(d["states"]) / max(float(d["seconds"]), 1e-9)
            verdict = "all hold" if ok else ", ".join(
                f"{p['name']}={p['verdict']}" for p in d["properties"] if p["verdict"] != "holds")
            print(f"{k:>2} {name:<16} {fmt_states(d['states'], complete):>10} "
                  f"{d['transitions']:>10} {secs:>8.2f} {rate:>9.0f} {float(d['max_rss_mb']):>6.0f}  "
                  f"{verdict}", flush=True)
            if reduced and complete:
                picc_total = secs
        if not available():
            print(f"{k:>2} {'spin':<16} skipped: spin or gcc not installed")
            continue
        model = export_promela(table, parse_instance(inst))
        with tempfile.TemporaryDirectory() as tmp:
            try:
                r = run_spin(model, tmp, timeout=args.timeout, memlim_mb=args.spin_memlim)
            except subprocess.TimeoutExpired:
                print(f"{k:>2} {'spin':<16} {'timeout':>10}")
                continue
        done = r.errors >= 0 and r.kind not in ("out of memory", "depth limit")
        verdict = ("no errors" if r.errors == 0 else f"{r.errors} error(s): {r.kind}") if done \
            else (r.kind or "did not finish")
        rate = r.states / max(r.pan_s, 1e-9)
        print(f"{k:>2} {'spin (total)':<16} {fmt_states(r.states, done):>10} {r.transitions:>10} "
              f"{r.total_s:>8.2f} {rate:>9.0f} {'':>6}  {verdict} "
              f"(spin {r.spin_s:.2f} + gcc {r.gcc_s:.2f} + pan {r.pan_s:.2f} s)", flush=True)
        if done and picc_total is not None:
            print(f"   picc / SPIN total time = {picc_total / r.total_s:.2f}")
            largest_both = (k, picc_total, r.total_s)
    if largest_both:
        k, p, s = largest_both
        print(f"largest instance both finished: k={k}: picc {p:.2f} s vs SPIN {s:.2f} s, "
              f"ratio {p / s:.2f} (target <= 10)")
    print()


if __name__ == "__main__":
    main()
