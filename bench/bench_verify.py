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

With ``--baseline DIR`` (a checkout of an earlier revision, e.g. made by
``git archive REV | tar -x -C DIR``) the reduced runs are repeated with that
revision's picc on the same instances, and the ratio of states per CPU second
is printed (the state counts must be equal).  The verifier's inner loop runs
compiled where ``setup.py`` built it (mypyc, ``picc/verify/_native``); the
bench prints which, and with ``--interpreted`` repeats the reduced runs with
``PICC_NATIVE=0`` (the same modules interpreted) and prints that ratio too.

States per second are per CPU second of the verification itself, measured
inside the ``picc verify`` process (``bench/timed_verify.py``:
``time.process_time`` around ``run_verify``, the same function in every
revision since 87e4b99 — the model's tables, the exploration with its
set-up and cold caches, the verdicts; not the interpreter's start-up, the
imports or compiling the spec, which on the small instances are most of the
process and would have to be subtracted as a start-up measured with noise of
its own).  With ``--repeat N`` (default 3) every reduced run of this
revision, the baseline and the interpreted one is made N times, the three
taking turns, and the median is printed (the machine is shared: wall time
is mostly other work's).  The process's whole CPU is printed beside it.
SPIN's per state ratio uses pan's own time.  ``B/state`` is the peak memory
above the start-up's per state (from 2,000 states on; the caches included).

At the end a summary puts side by side, per instance: picc's states per CPU
second, the baseline's (and the ratio), the ratio to the figures the verifier
speed issue started from (740-1,400 states/s, printed with it), and pan's
states per second with its ratio to picc's; then the paper's four-joiner
instance against its target of 30 s and the largest instance that finished.

Runs are capped (``--max-states``, ``--timeout``); a capped run prints
``>N``.  Usage: ``python bench/bench_verify.py [--joiners K] [--spec FILE]...
[--baseline DIR]``; by default the paper's protocol runs up to four joiners and
the locked one up to five.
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
from dataclasses import dataclass
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
# runs picc verify and measures the verification's own CPU in the process
TIMED = os.path.join(ROOT, "bench", "timed_verify.py")

from picc.diagnostics import Diagnostics
from picc.verify.instance import parse_instance
from picc.verify.promela import export_promela
from picc.verify.run import load_table
from picc.verify.spin import available, run_spin

# The verifier's speed when the speed issue was filed: 740-1,400 states/s
# (the four properties, symmetry and partial-order reduction, these platoon
# instances); the summary prints the ratio to both ends.
ISSUE_RATE = (740.0, 1400.0)
FOUR_JOINERS_TARGET_S = 30.0
# pan stopped at one of its own bounds: it did not finish
PAN_LIMITS = ("out of memory", "depth limit", "state vector too large", "too many processes",
              "timeout")



@dataclass
class Row:
    """One instance of the summary."""

    spec: str
    k: int
    states: int
    cpu: float                  # of the whole picc verify process (median)
    vcpu: float                 # of the verification, measured in the process (median)
    wall: float
    rate: float                 # states per CPU second of the verification
    complete: bool
    base_rate: float | None = None
    interp_rate: float | None = None
    pan_rate: float | None = None


SUMMARY: list[Row] = []


def instance(k: int) -> str:
    return f"Leader, Follower x{k}, " + ", ".join(f"Joiner@{i + 2}" for i in range(k))


def run_picc(spec: str, inst: str, reduced: bool, max_states: int, timeout: float,
             checkout: str = ROOT, native: bool = True) -> dict[str, Any]:
    """``picc verify`` of one instance in a process of its own (``checkout``:
    the source tree whose picc runs); adds its wall and CPU time."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "cpu.json")
        cmd = [sys.executable, TIMED, out, "verify", spec, "--instance", inst, "--json",
               "--max-states", str(max_states)]
        if not reduced:
            cmd += ["--no-symmetry", "--no-por"]
        env = dict(os.environ, PYTHONPATH=checkout, PICC_NATIVE="1" if native else "0")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                                  check=False, cwd=checkout, env=env)
        except subprocess.TimeoutExpired:
            return {"timeout": True, "seconds": timeout}
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        data = json.loads(proc.stdout)
        with open(out, encoding="utf-8") as f:
            data["verify_cpu"] = float(json.load(f)["verify_cpu"])
    data["wall"] = wall
    data["cpu"] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return data


def median(xs: list[float]) -> float:
    ys = sorted(xs)
    n = len(ys)
    return ys[n // 2] if n % 2 else (ys[n // 2 - 1] + ys[n // 2]) / 2


_STARTUP: dict[tuple[str, str, bool], float] = {}


def startup_mb(checkout: str, spec: str, native: bool = True) -> float:
    """Peak MB of ``picc verify`` on an instance of one vehicle: start-up
    (imports, compiling the spec) with next to no exploration; the median of 3."""
    key = (checkout, spec, native)
    if key not in _STARTUP:
        runs = [run_picc(spec, "Leader", True, 1000, 120.0, checkout, native) for _ in range(3)]
        _STARTUP[key] = median([float(r["max_rss_mb"]) for r in runs])
    return _STARTUP[key]


def fmt_states(n: object, complete: bool) -> str:
    return f"{n}" if complete else f">{n}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--joiners", type=int, default=None,
                    help="joiners up to K for every spec (default: 4 for platoon.pi, "
                         "5 for platoon_locked.pi)")
    ap.add_argument("--baseline", metavar="DIR", default=None,
                    help="a checkout of an earlier revision to compare with")
    ap.add_argument("--baseline-joiners", type=int, default=4, metavar="K",
                    help="run the baseline for k up to this (default 4)")
    ap.add_argument("--no-spin", action="store_true", help="leave SPIN out")
    ap.add_argument("--repeat", type=int, default=3, metavar="N",
                    help="run each reduced instance N times (this revision, the baseline and "
                         "the interpreted one taking turns) and print the medians (default 3)")
    ap.add_argument("--interpreted", action="store_true",
                    help="also run the reduced instances with the verifier interpreted "
                         "(PICC_NATIVE=0)")
    ap.add_argument("--spec", action="append", default=None,
                    help="spec to measure (repeatable; default: platoon.pi and platoon_locked.pi)")
    ap.add_argument("--max-states", type=int, default=3_000_000)
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--spin-memlim", type=int, default=2048, metavar="MB",
                    help="memory bound for pan (default 2048 MB)")
    ap.add_argument("--unreduced-up-to", type=int, default=1,
                    help="run picc without reductions for k up to this (default 1)")
    args = ap.parse_args()
    specs = [(s, args.joiners or 4) for s in args.spec] if args.spec else [
        (os.path.join(ROOT, "examples", "platoon", n), args.joiners or k)
        for n, k in (("platoon.pi", 4), ("platoon_locked.pi", 5))]
    if args.baseline:
        print(f"baseline: {args.baseline}")
    mode = subprocess.run([sys.executable, "-c", ("from picc.verify import _native; "
                           "print(_native.status()[1])")], capture_output=True, text=True,
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), check=True)
    print(f"picc's verifier: {mode.stdout.strip()}")
    print(f"load average at the start: {os.getloadavg()[0]:.1f} (2 cores)")
    for spec, joiners in specs:
        bench_spec(spec, joiners, args)
    summary()
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


def summary() -> None:
    lo, hi = ISSUE_RATE
    print(f"summary: states per CPU second of the verification; the issue's figures: {lo:.0f}-{hi:.0f} states/s")
    print(f"{'spec':<18} {'k':>2} {'states':>9} {'vCPU s':>7} {'picc':>7} {'baseline':>8} "
          f"{'ratio':>6} {'interp.':>7} {'ratio':>6} {'/issue':>10} {'pan':>8} {'pan/picc':>8}")
    for r in SUMMARY:
        base = (f"{r.base_rate:>8.0f} {r.rate / r.base_rate:>5.1f}x" if r.base_rate
                else f"{'-':>8} {'-':>6}")
        base += (f" {r.interp_rate:>7.0f} {r.rate / r.interp_rate:>5.1f}x" if r.interp_rate
                 else f" {'-':>7} {'-':>6}")
        pan = (f"{r.pan_rate:>8.0f} {r.pan_rate / r.rate:>7.1f}x" if r.pan_rate
               else f"{'-':>8} {'-':>8}")
        states = fmt_states(r.states, r.complete)
        print(f"{r.spec:<18} {r.k:>2} {states:>9} {r.vcpu:>7.2f} {r.rate:>7.0f} {base} "
              f"{r.rate / hi:>4.0f}-{r.rate / lo:<4.0f}x {pan}")
    for r in SUMMARY:
        if r.spec == "platoon.pi" and r.k == 4 and r.complete:
            verdict = "met" if r.cpu <= FOUR_JOINERS_TARGET_S else "NOT met"
            print(f"the paper's four-joiner instance: {r.states} states in {r.cpu:.1f} s CPU "
                  "(the whole process), "
                  f"{r.wall:.1f} s wall (target <= {FOUR_JOINERS_TARGET_S:.0f} s): {verdict}")
    done = [r for r in SUMMARY if r.complete]
    if done:
        big = max(done, key=lambda r: r.states)
        print(f"largest instance that finished: {big.spec} with {big.k} joiners, "
              f"{big.states} states, {big.cpu:.1f} s CPU (the whole process)")


def bench_spec(spec: str, joiners: int, args: argparse.Namespace) -> None:
    table, _ = load_table(spec, Diagnostics())
    assert table is not None
    print(f"spec {os.path.relpath(spec, ROOT)}; caps: {args.max_states} states, "
          f"{args.timeout:.0f} s per run, pan {args.spin_memlim} MB")
    print(f"{'k':>2} {'tool':<16} {'states':>10} {'trans':>10} {'wall s':>8} {'CPU s':>8} "
          f"{'verify s':>8} {'states/s':>9} {'MB':>6} {'B/state':>7}  verdict")
    print("   (CPU s: the whole process; verify s: the verification's own CPU, which "
          "states/s divides by)")
    largest_both: tuple[int, float, float] | None = None
    for k in range(1, joiners + 1):
        inst = instance(k)
        print(f"-- k={k}: {inst}")
        picc_total = None
        picc_rate: dict[str, tuple[float, int]] = {}
        row: Row | None = None
        runs = [("picc sym+por", True, ROOT, True)]
        if args.interpreted:
            runs.append(("interp. sym+por", True, ROOT, False))
        if args.baseline and k <= args.baseline_joiners:
            runs.append(("baseline sym+por", True, args.baseline, False))
        if k <= args.unreduced_up_to:
            runs.append(("picc no-reduct.", False, ROOT, True))
        # the reduced runs N times each, taking turns (the unreduced one once)
        results: dict[str, list[dict[str, Any]]] = {name: [] for name, *_ in runs}
        for rep in range(max(1, args.repeat)):
            for name, reduced, checkout, native in runs:
                if (rep and not reduced) or (results[name] and results[name][-1].get("timeout")):
                    continue
                results[name].append(run_picc(spec, inst, reduced, args.max_states,
                                              args.timeout, checkout, native))
        for name, reduced, checkout, native in runs:
            ds = results[name]
            if any(d.get("timeout") for d in ds):
                print(f"{k:>2} {name:<16} {'timeout':>10}")
                continue
            d = ds[-1]
            counts = {int(x["states"]) for x in ds}
            if len(counts) != 1:
                print(f"{k:>2} {name:<16} STATE COUNTS DIFFER BETWEEN RUNS: {sorted(counts)}")
            ok = all(p["verdict"] == "holds" for p in d["properties"])
            complete = bool(d["complete"])
            secs = median([float(x["wall"]) for x in ds])
            cpu = median([float(x["cpu"]) for x in ds])
            vcpu = median([float(x["verify_cpu"]) for x in ds])
            # per CPU second of the verification, measured in the process
            rate = int(d["states"]) / max(vcpu, 1e-6)
            picc_rate[name] = (rate, int(d["states"]))
            if name == "picc sym+por":
                row = Row(os.path.basename(spec), k, int(d["states"]), cpu, vcpu, secs, rate,
                          complete)
                SUMMARY.append(row)
            elif name == "baseline sym+por" and row is not None:
                row.base_rate = rate
            elif name == "interp. sym+por" and row is not None:
                row.interp_rate = rate
            verdict = "all hold" if ok else ", ".join(
                f"{p['name']}={p['verdict']}" for p in d["properties"] if p["verdict"] != "holds")
            # the peak memory above the start-up's, per state (caches included)
            per = ((float(d["max_rss_mb"]) - startup_mb(checkout, spec, native)) * (1 << 20)
                   / int(d["states"]))
            per_s = f"{per:>7.0f}" if int(d["states"]) >= 2000 else f"{'-':>7}"
            runs_s = (f"  (median of {len(ds)}: " + ", ".join(
                f"{float(x['verify_cpu']):.3f}" for x in ds) + " s)") if len(ds) > 1 else ""
            print(f"{k:>2} {name:<16} {fmt_states(d['states'], complete):>10} "
                  f"{d['transitions']:>10} {secs:>8.2f} {cpu:>8.2f} {vcpu:>8.3f} {rate:>9.0f} "
                  f"{float(d['max_rss_mb']):>6.0f} {per_s}  {verdict}{runs_s}", flush=True)
            if name == "picc sym+por" and complete:
                picc_total = secs
        if "baseline sym+por" in picc_rate and "picc sym+por" in picc_rate:
            (new, n1), (old, n0) = picc_rate["picc sym+por"], picc_rate["baseline sym+por"]
            same = "same states" if n1 == n0 else f"STATE COUNTS DIFFER: {n1} vs {n0}"
            if n1 >= 2000:
                print(f"   states/s now / baseline = {new / old:.1f}x ({same})")
            else:
                print(f"   ({same}; too few states to compare the speed)")
        if "interp. sym+por" in picc_rate and "picc sym+por" in picc_rate:
            (new, n1), (old, n0) = picc_rate["picc sym+por"], picc_rate["interp. sym+por"]
            same = "same states" if n1 == n0 else f"STATE COUNTS DIFFER: {n1} vs {n0}"
            print(f"   states/s compiled / interpreted = {new / old:.1f}x ({same})")
        if args.no_spin:
            continue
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
        done = r.errors >= 0 and r.kind not in PAN_LIMITS
        verdict = ("no errors" if r.errors == 0 else f"{r.errors} error(s): {r.kind}") if done \
            else (r.kind or "did not finish")
        rate = r.states / max(r.pan_s, 1e-9)
        if row is not None and r.states >= 2000:
            row.pan_rate = rate
        print(f"{k:>2} {'spin (total)':<16} {fmt_states(r.states, done):>10} {r.transitions:>10} "
              f"{r.total_s:>8.2f} {'':>8} {rate:>9.0f} {'':>6}  {verdict} "
              f"(spin {r.spin_s:.2f} + gcc {r.gcc_s:.2f} + pan {r.pan_s:.2f} s)", flush=True)
        if "picc sym+por" in picc_rate and min(r.states, picc_rate["picc sym+por"][1]) >= 2000:
            print(f"   per state: pan {rate / picc_rate['picc sym+por'][0]:.1f}x faster than picc")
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
