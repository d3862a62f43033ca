"""Campaign engine benchmark: a 400-run campaign of short runs, serial
against the embedded Dask cluster, and the engine's cost per run.

    .venv/bin/python bench/bench_sweep.py [--runs 400] [--duration 1.0] [--workers N]

The campaign: examples/platoon/homogeneous.toml (nine vehicles, generated
controllers over the CAN bus) shortened to ``--duration`` seconds, over
seeds x beacon-loss rates (0, 0.1, 0.2, 0.3), ``--runs`` runs in all.

1. **bare**: a run as ``picc simulate`` makes it, in this process (check the
   scenario, compiled controllers from the cache, the loop, the summary):
   median over 20 runs;
2. **engine, in process**: the same run through the campaign engine's
   worker function (the overrides set into the scenario table, the scenario
   written and checked, the loop, the summary's figures): median over 20;
   the difference is the engine's own cost per run;
3. **serial**: the whole campaign in this process, one run after the other;
4. **cluster**: the whole campaign on an embedded LocalCluster of
   ``--workers`` processes (default: one per core), counting the cluster's
   start and each worker's imports and first compile; and the same from the
   first result on (the steady state).

Speedups are serial wall time over cluster wall time, measured in this one
run.  The machine is shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.campaign.engine import base_of, cluster, execute
from picc.campaign.spec import load_campaign
from picc.campaign.worker import run_one
from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import report
from picc.sim.loop import run as run_loop
from picc.sim.prepare import prepare

SCENARIO = ROOT / "examples" / "platoon" / "homogeneous.toml"
LOSSES = (0.0, 0.1, 0.2, 0.3)


def campaign_file(tmp: Path, runs: int, duration: float) -> Path:
    seeds = max(1, runs // len(LOSSES))
    p = tmp / "bench.toml"
    p.write_text(f'[campaign]\nname = "bench"\nscenario = "{SCENARIO}"\n'
                 f'[set]\n"scenario.duration_s" = {duration}\n'
                 f"[axes]\nseed = {{ from = 1, to = {seeds} }}\n"
                 f'"radio.beacon_loss" = {list(LOSSES)}\n', encoding="utf-8")
    return p


def bare_run(path: str) -> tuple[float, float]:
    """(wall, CPU) seconds of one run as picc simulate makes it."""
    t, c = time.perf_counter(), time.process_time()
    diags, sources = Diagnostics(), SourceMap()
    prepared = prepare(path, diags, sources)
    if prepared is None:
        raise SystemExit(render_all(diags.sorted(), sources))
    result = run_loop(*prepared)
    report.summary(result)
    return time.perf_counter() - t, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=20, help="runs for the medians of 1 and 2")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    cpath = campaign_file(tmp, args.runs, args.duration)
    c = load_campaign(str(cpath), Diagnostics(), SourceMap())
    assert c is not None
    runs = c.runs()
    base = base_of(c)
    one = tmp / "one.toml"
    one.write_text(SCENARIO.read_text(encoding="utf-8").replace(
        'spec = "platoon.pi"', f'spec = "{SCENARIO.parent / "platoon.pi"}"').replace(
        "duration_s = 60.0", f"duration_s = {args.duration}"), encoding="utf-8")
    print(f"campaign: {len(runs)} runs of {args.duration:g} s (homogeneous, 9 vehicles), "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start")

    bare_run(str(one))                                   # warm: compile, numba, imports
    run_one(base, 0, runs[0].key, runs[0].overrides)
    bare, eng, bare_c, eng_c = [], [], [], []
    for k in range(args.repeat):                         # interleaved: same noise for both
        w, cpu = bare_run(str(one))
        bare.append(w)
        bare_c.append(cpu)
        r = runs[(k * len(LOSSES)) % len(runs)]          # loss 0, as the bare run
        t, c0 = time.perf_counter(), time.process_time()
        rec = run_one(base, r.index, r.key, r.overrides)
        eng.append(time.perf_counter() - t)
        eng_c.append(time.process_time() - c0)
        assert rec["status"] == "ok", rec
    b, e = statistics.median(bare), statistics.median(eng)
    bc, ec = statistics.median(bare_c), statistics.median(eng_c)
    print(f"1. bare run in process:        median wall {1000 * b:7.1f} ms, CPU {1000 * bc:6.1f} ms")
    print(f"2. engine run in process:      median wall {1000 * e:7.1f} ms, CPU {1000 * ec:6.1f} ms"
          f"; overhead {100 * (e - b) / b:+.1f} % wall, {100 * (ec - bc) / bc:+.1f} % CPU "
          "(target <= 10 %)")

    recs: list[dict] = []
    t = time.perf_counter()
    execute(base, runs, None, recs.append)
    serial = time.perf_counter() - t
    assert all(r["status"] == "ok" for r in recs), [r for r in recs if r["status"] != "ok"][:1]
    print(f"3. serial, {len(runs)} runs:         {serial:8.2f} s   "
          f"({1000 * serial / len(runs):.1f} ms a run)")

    got: list[tuple[float, dict]] = []
    t = time.perf_counter()
    with cluster(args.workers, None) as client:
        up = time.perf_counter() - t
        nw = len(client.scheduler_info()["workers"])
        execute(base, runs, client, lambda rec: got.append((time.perf_counter(), rec)))
        done = time.perf_counter()
    total = done - t
    first = got[0][0]
    steady = (done - first) * len(runs) / max(1, len(runs) - 1)
    assert sorted(r["key"] for _, r in got) == sorted(r["key"] for r in recs)
    same = {r["key"]: r["trace_sha256"] for r in recs} == {
        r["key"]: r["trace_sha256"] for _, r in got}
    print(f"4. cluster, {nw} workers:         {total:8.2f} s   (cluster up in {up:.2f} s, "
          f"first result at {first - t:.2f} s); speedup {serial / total:.2f}x "
          f"(target >= 1.7x on 2 cores)")
    print(f"   steady state (from the first result on, per run as if all ran so): "
          f"{steady:.2f} s, speedup {serial / steady:.2f}x")
    w_serial = statistics.median(r["wall_time_s"] for r in recs)
    w_cluster = statistics.median(r["wall_time_s"] for _, r in got[len(got) // 4:])
    c_serial = statistics.median(r["cpu_time_s"] for r in recs)
    c_cluster = statistics.median(r["cpu_time_s"] for _, r in got[len(got) // 4:])
    print(f"   a run, median (on the workers from the second quarter on): wall {1000 * w_serial:.1f}"
          f" ms serial, {1000 * w_cluster:.1f} ms on a worker; CPU {1000 * c_serial:.1f} ms "
          f"serial, {1000 * c_cluster:.1f} ms on a worker ({100 * (c_cluster / c_serial - 1):+.1f}"
          " %, the worker process's own threads included)")
    print(f"   same traces as serial: {same}; load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
