"""Campaign engine benchmark: a 400-run campaign of short runs, serial
against the embedded Dask cluster, and the engine's cost per run.

    .venv/bin/python bench/bench_sweep.py [--runs 400] [--duration 30] [--workers N]
                                          [--repeat 3] [--wait-quiet SECONDS]

The campaign is examples/platoon/campaign.toml made bigger: the homogeneous
experiment (nine vehicles, generated controllers over the CAN bus), runs of
``--duration`` seconds of simulated time (default 30, the example's), over
seeds x CAN frame-loss rates (0, 0.1, 0.2, 0.3), with the example's two STL
requirements monitored in every run; ``--runs`` runs in all.

1. **bare**: a run as ``picc simulate`` makes it, in this process (check the
   scenario, compiled controllers from the cache, the loop, the summary with
   its requirements): median of ``--repeat-run`` runs;
2. **engine, in process**: the same run through the campaign engine's worker
   function (the overrides set into the scenario table, the scenario written
   and checked, the loop, the summary, the row's figures), interleaved with
   1: the difference is the engine's own cost per run;
3. ``--repeat`` rounds, each the whole campaign **serially** in this process
   and on a new embedded **cluster** of ``--workers`` processes (default one
   per core), in alternating order so that both see the same machine.  The
   cluster's time is split into its start (scheduler and worker processes up),
   the workers' warm-up (picc imported, the compiled controllers loaded, one
   run each) and the campaign itself; the speedup is given with the start and
   warm-up counted and without them.  Each round also runs the campaign's
   runs in **two plain processes** (forks of this warm process, each running
   every other run serially, no Dask, nothing shared but the machine): what
   two cores give two independent processes in that round, the ceiling of
   any engine's speedup there.  The cluster's speedup over it is the
   engine's efficiency, which the machine's own swings (the same runs' CPU
   moving by half from round to round when both cores are busy) do not hide.
4. with ``--whole-process ROUNDS``: ``picc sweep`` as a user runs it, each a
   new process with a new output folder, ``--workers 0`` (serially, in that
   process) against the default embedded cluster, alternating: wall time of
   the whole command (Python's start, imports, the campaign's check, the
   runs, the table and the report's plots).

The machine is shared: for every timed phase the bench reads the machine's
CPU use (/proc/stat) and prints how many cores other work held meanwhile
(``others``), beside the load average.  Medians are over the rounds.  Where
the kernel groups processes by session (``sched_autogroup``, the default on
many Linux systems), the cluster's workers, started from this session, share
this session's part of the CPU: when other sessions keep the cores busy the
cluster gets no more CPU than the serial run, and only rounds with ``others``
near zero measure the engine; ``--wait-quiet SECONDS`` waits before each
round (up to that long) until other work holds under 0.3 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Self

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import tomli_w

from picc.campaign.engine import base_of, cluster, execute
from picc.campaign.overrides import apply
from picc.campaign.spec import Run, load_campaign
from picc.campaign.worker import Base, run_one
from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import report
from picc.sim.loop import run as run_loop
from picc.sim.prepare import prepare

EXAMPLE = ROOT / "examples" / "platoon"
LOSSES = (0.0, 0.1, 0.2, 0.3)


def campaign_file(tmp: Path, runs: int, duration: float) -> Path:
    """examples/platoon/campaign.toml with ``runs // 4`` seeds and runs of ``duration``."""
    seeds = max(1, runs // len(LOSSES))
    p = tmp / "bench.toml"
    p.write_text(
        f'[campaign]\nname = "bench"\nscenario = "{EXAMPLE / "homogeneous.toml"}"\n'
        f'[set]\n"scenario.duration_s" = {duration}\n'
        '"can.faults" = [{ kind = "loss", probability = 0.0 }]\n'
        f"[axes]\nseed = {{ from = 1, to = {seeds} }}\n"
        f'"can.faults[0].probability" = {list(LOSSES)}\n'
        '[requirements]\nsafe_gap = "always (gap >= 2.0)"\n'
        f'joined = "eventually[0:{duration:g}] (all_joined)"\n', encoding="utf-8")
    return p


def autogroup() -> str:
    """Whether the kernel shares the CPU between sessions rather than processes."""
    try:
        with open("/proc/sys/kernel/sched_autogroup_enabled", encoding="ascii") as f:
            on = f.read().strip() == "1"
    except OSError:
        return "autogroup unknown"
    return ("autogroup on: this session's processes, the cluster's workers among them, "
            "share one session's part of the CPU when other sessions are busy"
            if on else "autogroup off")


def machine_cpu() -> float:
    """CPU seconds the whole machine has spent busy since boot (steal included)."""
    with open("/proc/stat", encoding="ascii") as f:
        v = [int(x) for x in f.readline().split()[1:9]]
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


class Phase:
    """Times a phase: wall time, this process's CPU, the workers' CPU, and the
    cores that other work on the machine held meanwhile."""

    def __init__(self, workers_cpu: Callable[[], float] = lambda: 0.0) -> None:
        self.workers_cpu = workers_cpu

    def __enter__(self) -> Self:
        self.w0 = self.workers_cpu()
        self.m0, self.c0, self.t0 = machine_cpu(), time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = time.perf_counter() - self.t0
        self.own = time.process_time() - self.c0
        self.machine = machine_cpu() - self.m0
        self.workers = self.workers_cpu() - self.w0
        self.others = max(0.0, self.machine - self.own - self.workers) / self.wall
        self.load = os.getloadavg()[0]


def wait_quiet(limit_s: float, cores: float = 0.3) -> str:
    """Wait (up to ``limit_s``) until other work holds under ``cores`` over 5 s."""
    t = time.perf_counter()
    while True:
        m, c = machine_cpu(), time.process_time()
        time.sleep(5.0)
        busy = (machine_cpu() - m - (time.process_time() - c)) / 5.0
        waited = time.perf_counter() - t
        if busy < cores or waited >= limit_s:
            return f"waited {waited:.0f} s for a quiet machine (others {busy:.2f} cores)"
        time.sleep(10.0)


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


def overhead(base: Base, runs: list[Run], tmp: Path, repeat: int) -> None:
    """Parts 1 and 2: a bare run against the same run through the engine."""
    r0 = runs[0]
    data = apply(base.data, r0.overrides)
    data["scenario"]["spec"] = str(EXAMPLE / data["scenario"]["spec"])
    one = tmp / "one.toml"
    one.write_text(tomli_w.dumps(data), encoding="utf-8")
    bare_run(str(one))                                   # warm: compile, imports
    run_one(base, r0.index, r0.key, r0.overrides)
    bare, eng, bare_c, eng_c = [], [], [], []
    with Phase() as ph:
        for _ in range(repeat):                          # interleaved: same noise for both
            w, cpu = bare_run(str(one))
            bare.append(w)
            bare_c.append(cpu)
            t, c0 = time.perf_counter(), time.process_time()
            rec = run_one(base, r0.index, r0.key, r0.overrides)
            eng.append(time.perf_counter() - t)
            eng_c.append(time.process_time() - c0)
            assert rec["status"] == "ok", rec
    b, e = statistics.median(bare), statistics.median(eng)
    bc, ec = statistics.median(bare_c), statistics.median(eng_c)
    print(f"1. bare run in process:    median wall {1000 * b:7.1f} ms, CPU {1000 * bc:6.1f} ms")
    print(f"2. engine run in process:  median wall {1000 * e:7.1f} ms, CPU {1000 * ec:6.1f} ms; "
          f"overhead {100 * (e - b) / b:+.1f} % wall, {100 * (ec - bc) / bc:+.1f} % CPU "
          f"(target <= 10 %)  [others {ph.others:.2f} cores, load {ph.load:.1f}]")


def serial_round(base: Base, runs: list[Run]) -> tuple[Phase, list[dict[str, Any]]]:
    recs: list[dict[str, Any]] = []
    with Phase() as ph:
        execute(base, runs, None, recs.append)
    assert all(r["status"] == "ok" for r in recs), [r for r in recs if r["status"] != "ok"][:1]
    return ph, recs


def pair_round(base: Base, runs: list[Run]) -> Phase:
    """The runs in two forked processes at once, every other run each, no engine."""
    with Phase() as ph:
        pids = []
        for k in range(2):
            pid = os.fork()
            if pid == 0:                                 # the child: its half, then out
                code = 0
                try:
                    for r in runs[k::2]:
                        if run_one(base, r.index, r.key, r.overrides)["status"] != "ok":
                            code = 1
                finally:
                    os._exit(code)
            pids.append(pid)
        waited = [os.wait4(pid, 0) for pid in pids]
    codes = [w[1] for w in waited]
    assert codes == [0, 0], codes
    ph.workers = sum(w[2].ru_utime + w[2].ru_stime for w in waited)
    ph.others = max(0.0, ph.machine - ph.own - ph.workers) / ph.wall
    return ph


def cluster_round(base: Base, runs: list[Run], workers: int | None
                  ) -> tuple[float, Phase, Phase, list[dict[str, Any]], int]:
    """(start, warm-up, campaign, records, workers) on a new embedded cluster."""
    recs: list[dict[str, Any]] = []
    t = time.perf_counter()
    with cluster(workers, None, base) as client:
        up = time.perf_counter() - t

        def workers_cpu() -> float:
            return sum(client.run(time.process_time).values())

        r0 = runs[0]
        with Phase(workers_cpu) as warm:                 # every worker: imports, compile, a run
            got = client.run(run_one, base, r0.index, r0.key, r0.overrides)
            assert all(r["status"] == "ok" for r in got.values()), got
        with Phase(workers_cpu) as ph:
            execute(base, runs, client, recs.append)
    return up, warm, ph, recs, len(got)


def whole_process(campaign: Path, tmp: Path, rounds: int, wait: float) -> None:
    """Part 4: ``picc sweep`` as whole processes, serial against the cluster."""
    import subprocess
    picc = [sys.executable, "-m", "picc"]
    walls: dict[str, list[float]] = {"serial": [], "cluster": []}
    for k in range(rounds):
        if wait > 0:
            print(f"   round {k + 1}: {wait_quiet(wait)}", flush=True)
        order = ("serial", "cluster") if k % 2 == 0 else ("cluster", "serial")
        got = {}
        for what in order:
            out = tmp / f"whole-{k}-{what}"
            extra = ["--workers", "0"] if what == "serial" else []
            with Phase() as ph:
                subprocess.run([*picc, "sweep", str(campaign), "--no-progress", "--out", str(out),
                                *extra], check=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
            walls[what].append(ph.wall)
            got[what] = (out / "results.csv").read_text(encoding="utf-8")
        assert got["serial"] == got["cluster"], "the tables differ"
        s, c = walls["serial"][-1], walls["cluster"][-1]
        print(f"4.{k + 1} picc sweep --workers 0 {s:6.2f} s | picc sweep (cluster) {c:6.2f} s "
              f"| {s / c:.2f}x; tables identical  [load {os.getloadavg()[0]:.1f}]", flush=True)
    print(f"   whole process, medians of {rounds}: serial {med(walls['serial']):.2f} s, cluster "
          f"{med(walls['cluster']):.2f} s, speedup "
          f"{med([a / b for a, b in zip(walls['serial'], walls['cluster'])]):.2f}x")


def med(xs: list[float]) -> float:
    return statistics.median(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--duration", type=float, default=30.0,
                    help="simulated seconds a run (default 30, the example campaign's)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="rounds of serial and cluster")
    ap.add_argument("--repeat-run", type=int, default=20, help="runs for the medians of 1 and 2")
    ap.add_argument("--wait-quiet", type=float, default=0.0, metavar="SECONDS",
                    help="before each round, wait up to this long for other work to stop")
    ap.add_argument("--whole-process", type=int, default=0, metavar="ROUNDS",
                    help="also time picc sweep as whole processes, serial and cluster, "
                         "this many rounds")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    campaign = campaign_file(tmp, args.runs, args.duration)
    c = load_campaign(str(campaign), Diagnostics(), SourceMap())
    assert c is not None
    runs = c.runs()
    base = base_of(c)
    print(f"campaign: {len(runs)} runs of {args.duration:g} s (homogeneous, 9 vehicles, "
          f"2 STL requirements), {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f} at the start; {autogroup()}")
    overhead(base, runs, tmp, args.repeat_run)

    serial, total, steady, starts, run_cpu_s, run_cpu_w, cpu_ratio = [], [], [], [], [], [], []
    pair, efficiency = [], []
    for k in range(args.repeat):
        if args.wait_quiet > 0:
            print(f"   round {k + 1}: {wait_quiet(args.wait_quiet)}", flush=True)
        order = (("serial", "pair", "cluster"), ("cluster", "serial", "pair"),
                 ("pair", "cluster", "serial"))[k % 3]
        for what in order:
            if what == "pair":
                two = pair_round(base, runs)
            elif what == "serial":
                ph, recs = serial_round(base, runs)
                s = ph
                srecs = recs
            else:
                up, warm, cl, crecs, nw = cluster_round(base, runs, args.workers)
        same = {r["key"]: r["trace_sha256"] for r in srecs} == {
            r["key"]: r["trace_sha256"] for r in crecs}
        assert same, "the cluster's traces differ from the serial ones"
        start = up + warm.wall
        serial.append(s.wall)
        total.append(start + cl.wall)
        steady.append(cl.wall)
        starts.append(start)
        run_cpu_s.append(med([r["cpu_time_s"] for r in srecs]))
        run_cpu_w.append(med([r["cpu_time_s"] for r in crecs]))
        cpu_ratio.append((cl.workers + cl.own) / s.own)
        pair.append(s.wall / two.wall)
        efficiency.append(s.wall / (start + cl.wall) / pair[-1])
        print(f"3.{k + 1} serial {s.wall:6.2f} s [others {s.others:.2f} cores, load {s.load:.1f}]"
              f" | cluster of {nw}: start {up:.2f} s + warm-up {warm.wall:.2f} s + "
              f"campaign {cl.wall:6.2f} s [others {cl.others:.2f} cores, load {cl.load:.1f}; "
              f"workers busy {cl.workers / cl.wall:.2f} cores, this process "
              f"{cl.own / cl.wall:.2f}; CPU {cl.workers + cl.own:.1f} s against {s.own:.1f} s serial] | speedup {s.wall / (start + cl.wall):.2f}x with the "
              f"start, {s.wall / cl.wall:.2f}x warm; traces identical", flush=True)
        print(f"    two plain processes {two.wall:6.2f} s [others {two.others:.2f} cores] | "
              f"{pair[-1]:.2f}x: the machine's ceiling this round; the cluster (start "
              f"included) made {100 * efficiency[-1]:.0f} % of it", flush=True)
    print(f"medians of {args.repeat}: serial {med(serial):.2f} s ({1000 * med(serial) / len(runs):.1f}"
          f" ms a run); cluster {med(total):.2f} s with its start ({med(starts):.2f} s), "
          f"{med(steady):.2f} s warm")
    print(f"   speedup {med([a / b for a, b in zip(serial, total)]):.2f}x with the start, "
          f"{med([a / b for a, b in zip(serial, steady)]):.2f}x warm (target >= 1.7x on 2 cores)")
    print(f"   two plain processes, no engine: {med(pair):.2f}x (rounds {min(pair):.2f}-"
          f"{max(pair):.2f}x); the cluster's share of it, start included: "
          f"{100 * med(efficiency):.0f} % (rounds {100 * min(efficiency):.0f}-"
          f"{100 * max(efficiency):.0f} %)")
    print(f"   a run's CPU (medians): {1000 * med(run_cpu_s):.1f} ms serial, "
          f"{1000 * med(run_cpu_w):.1f} ms on a worker "
          f"({100 * (med(run_cpu_w) / med(run_cpu_s) - 1):+.1f} %, the worker process's own "
          f"threads included); the whole campaign's CPU on the cluster (workers, scheduler, "
          f"client) {med(cpu_ratio):.2f}x the serial campaign's; load average "
          f"{os.getloadavg()[0]:.1f} at the end")
    if args.whole_process:
        whole_process(campaign, tmp, args.whole_process, args.wait_quiet)


if __name__ == "__main__":
    main()
