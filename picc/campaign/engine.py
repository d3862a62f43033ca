"""Running a campaign's runs: on Dask distributed (an embedded ``LocalCluster``
of worker processes, or an existing cluster by its scheduler's address), or
in this process; recording each run as it finishes, resuming, and the table.

Each finished run is appended at once to ``runs.jsonl`` in the output folder
(one JSON record a line, flushed), so a campaign that is stopped loses only
the runs in flight; the same command again skips every run whose key (a hash
of the campaign's files and the run's overrides) is already recorded there.
Runs whose worker was lost are recorded with status ``lost`` and are run
again on resume.  The table (``results.parquet``, ``results.csv``) is built
from the records, one row per run in the campaign's order, so it does not
depend on which worker ran what or when.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .spec import Campaign, Run
from .worker import Base, run_one, warm

RUNS_FILE = "runs.jsonl"
FIGURES = ("sim_time_s", "vehicles", "joins_requested", "joins_completed", "joins_aborted",
           "joins_unfinished", "collisions", "min_gap_m", "time_below_floor_s",
           "min_time_headway_s", "min_ttc_s", "spacing_error_max_m", "join_time_max_s",
           "settle_s", "can_frames", "can_lost", "can_max_bus_load", "can_latency_max_s", "pi_messages",
           "mpc_failures", "unanswered_services", "trace_sha256")
FINAL = ("ok", "error")


def base_of(c: Campaign) -> Base:
    return Base(c.digest, c.scenario_path, c.base, c.files)


def read_records(out: Path) -> dict[str, dict[str, Any]]:
    """The last record of each run key in ``out/runs.jsonl`` (a torn last line is skipped)."""
    recs: dict[str, dict[str, Any]] = {}
    p = out / RUNS_FILE
    if not p.is_file():
        return recs
    with p.open(encoding="utf-8") as f:
        for line in f:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("key"), str):
                recs[rec["key"]] = rec
    return recs


class Recorder:
    """Appends records to ``runs.jsonl`` as they come."""

    def __init__(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.f = (out / RUNS_FILE).open("a", encoding="utf-8")

    def __call__(self, rec: dict[str, Any]) -> None:
        self.f.write(json.dumps(rec, sort_keys=True) + "\n")
        self.f.flush()

    def close(self) -> None:
        self.f.close()


# Dask's defaults are made for interactive clusters that someone watches.
# The embedded cluster's processes do nothing but runs, so the watching is
# switched off or slowed down:
# * the workers' statistical profiler samples the running task's stack every
#   10 ms under the GIL: +10 % of CPU on every run (79.6 against 69.9 ms a
#   30 s run, +4 % without it); nobody reads a campaign's profiles;
# * the event-loop health tick (every 20 ms), the system monitor (every
#   500 ms: psutil's CPU, memory, network and disk counters) and the memory
#   monitor (every 100 ms) wake each process's event loop, which then takes
#   the GIL from the run: an idle cluster of two held 0.04 of a core in the
#   submitting process and 0.045 in its workers, 0.009 and 0.007 with these.
#   The memory limits are still enforced, checked every second.
EMBEDDED_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def start_method() -> str:
    """How the embedded cluster starts its worker processes: ``fork`` on Linux,
    else ``spawn`` (Dask's default; macOS's fork is unsafe with its system
    libraries, Windows has none).

    A spawned worker is a new interpreter that imports Dask and picc, loads
    the compiled controllers and parses the requirements before its first
    run: 0.5-0.7 s of CPU each, the better part of the cluster's start.  A
    forked one is a copy of this process, where all of that is done once,
    before the fork (:func:`picc.campaign.worker.warm`)."""
    import multiprocessing
    if sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods():
        return "fork"
    return "spawn"


@contextmanager
def cluster(workers: int | None, scheduler: str | None,
            base: Base | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler``'s cluster, else on an embedded LocalCluster
    of ``workers`` single-threaded worker processes (default: one per core).

    With ``base`` (the campaign's) and workers that are forked
    (:func:`start_method`), this process is warmed for its runs first, so that
    every worker starts warm."""
    from distributed import Client, LocalCluster
    if scheduler:
        client = Client(scheduler, timeout="20s")
        try:
            yield client
        finally:
            client.close()
        return
    import dask
    n = workers or os.cpu_count() or 1
    method = start_method()
    if method == "fork" and base is not None:
        warm(base)
    config = {**EMBEDDED_CONFIG, "distributed.worker.multiprocessing-method": method}
    with dask.config.set(config), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL) as lc, \
            Client(lc) as client:
        yield client


TASK_S = 2.0          # a task's target length: short runs go to workers several at a time
MAX_BATCH = 32


def run_batch(base: Base, batch: list[tuple[int, str, dict[str, Any]]]) -> list[dict[str, Any]]:
    """Several runs in one task (on a worker): their records, in order."""
    return [run_one(base, index, key, overrides) for index, key, overrides in batch]


class Stopped(Exception):
    """The campaign was asked to stop (Ctrl-C); the runs in flight were cancelled."""


def execute(base: Base, runs: Sequence[Run], client: Any | None,
            on_record: Callable[[dict[str, Any]], None], window: int | None = None,
            stop: threading.Event | None = None) -> None:
    """Run ``runs``: on ``client``'s cluster, or in this process when it is None.

    At most ``window`` tasks (default four per worker thread, at least 16) are
    in flight at once, so a million-run campaign is never a million futures
    on the scheduler; the campaign's base goes to every worker once.  A task
    is one run at first, two per worker thread, until runs have come back;
    then short runs are sent several to a task (about ``TASK_S`` of work
    each, at most ``MAX_BATCH``, fewer as the campaign's end nears so that
    the workers finish together), so that Dask's own cost per task stays
    small against the runs'.  Records
    come back in any order; the table sorts them.  When ``stop`` is set, the
    runs in flight are cancelled and :class:`Stopped` is raised."""
    if client is None:
        for r in runs:
            if stop is not None and stop.is_set():
                raise Stopped
            on_record(run_one(base, r.index, r.key, r.overrides))
        return
    from distributed import wait
    nthreads = client.nthreads()
    threads = max(1, sum(nthreads.values())) if nthreads else 1
    window = window or max(16, 4 * threads)
    base_f = client.scatter(base, broadcast=True, hash=False)
    pending = list(runs)
    pending.reverse()                     # pop() from the end: campaign order
    by_future: dict[Any, list[Run]] = {}
    times: list[float] = []

    def timed() -> bool:
        """Whether enough runs have come back to size the tasks by their time."""
        return len(times) >= threads

    def batch_size() -> int:
        if not timed():
            return 1
        run_s = sorted(times)[len(times) // 2]
        fair = max(1, len(pending) // (2 * threads))     # keep the tail balanced
        return max(1, min(MAX_BATCH, fair, int(TASK_S / max(run_s, 1e-3))))

    def submit() -> Any | None:
        if not pending:
            return None
        batch = [pending.pop() for _ in range(min(batch_size(), len(pending)))]
        fut = client.submit(run_batch, base_f, [(r.index, r.key, r.overrides) for r in batch],
                            key=f"picc-runs-{batch[0].key}-{batch[0].index}-{len(batch)}",
                            pure=False, retries=0)
        by_future[fut] = batch
        return fut

    for _ in range(min(window, 2 * threads)):     # one running, one queued per thread
        submit()
    try:
        while by_future:
            if stop is not None and stop.is_set():
                raise Stopped
            try:
                done, _ = wait(list(by_future), timeout=0.25, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for fut in sorted(done, key=lambda f: by_future[f][0].index):
                batch = by_future.pop(fut)
                try:
                    recs = fut.result()
                except Exception as e:  # noqa: BLE001 - the worker died or the task could not run
                    recs = [{"index": r.index, "key": r.key, "status": "lost",
                             "error": f"{type(e).__name__}: {e}"} for r in batch]
                for rec in recs:
                    if "wall_time_s" in rec:
                        times.append(float(rec["wall_time_s"]))
                    on_record(rec)
            # until the runs are timed, two single runs per thread; then the window
            in_flight = window if timed() else min(window, 2 * threads)
            while pending and len(by_future) < in_flight:
                submit()
    finally:
        for fut in list(by_future):
            fut.cancel()


def _cell(v: Any) -> Any:
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return json.dumps(v, sort_keys=True)


def table(c: Campaign, runs: Sequence[Run], recs: dict[str, dict[str, Any]]
          ) -> tuple[list[str], list[list[Any]]]:
    """The campaign's table: one row per run, in the campaign's order."""
    reqs: set[str] = set()
    for r in runs:
        rec = recs.get(r.key, {})
        reqs.update(k for k in rec if k.startswith("req_"))
    cols = ["run", *(a.name for a in c.axes), "status", "error", *FIGURES, *sorted(reqs)]
    rows = []
    for r in runs:
        rec = recs.get(r.key) or {"status": "not run", "error": None}
        row: list[Any] = [r.index, *(_cell(v) for v in r.values), rec.get("status"),
                          rec.get("error")]
        row.extend(_cell(rec.get(k)) for k in (*FIGURES, *sorted(reqs)))
        rows.append(row)
    return cols, rows


def write_table(out: Path, cols: list[str], rows: list[list[Any]]) -> None:
    """``results.parquet`` (pyarrow) and ``results.csv``."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = {}
    for k, name in enumerate(cols):
        vals = [row[k] for row in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {int, float} and float in kinds:
            vals = [None if v is None else float(v) for v in vals]
        elif len(kinds) > 1:
            vals = [None if v is None else str(v) for v in vals]
        arrays[name] = pa.array(vals)
    pq.write_table(pa.table(arrays), out / "results.parquet")
    with (out / "results.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for row in rows:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v)
                        for v in row])
