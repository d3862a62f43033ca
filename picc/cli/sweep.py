"""``picc sweep CAMPAIGN.toml``: run every combination of a campaign's axes
on Dask distributed (an embedded cluster of worker processes, or an existing
one with ``--scheduler``), one row per run in results.parquet and results.csv,
an aggregate report and plots; the same command again resumes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from picc.diagnostics import Diagnostics, SourceMap, render_all


def add_engine_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the embedded cluster (default: one per core); "
                   "0 runs in this process, without a cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sweep", help="run a campaign of scenarios on a Dask cluster",
                       description=__doc__)
    p.add_argument("campaign", metavar="CAMPAIGN.toml",
                   help="the campaign: a scenario and its parameter grid (docs/campaigns.md)")
    p.add_argument("--out", metavar="DIR", help="output folder (default out/<campaign name>)")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    add_engine_args(p)
    p.set_defaults(func=run)


def check_engine_args(args: argparse.Namespace, cmd: str) -> str | None:
    if args.workers is not None and args.workers < 0:
        return f"picc {cmd}: --workers must be >= 0"
    if args.workers is not None and args.scheduler:
        return f"picc {cmd}: give --workers or --scheduler, not both"
    if args.scheduler is not None and "://" not in args.scheduler:
        return f"picc {cmd}: --scheduler wants an address such as tcp://127.0.0.1:8786"
    return None


def load(path: str, cmd: str, as_json: bool = False) -> tuple[Any, int]:
    """The campaign, or (None, exit code) with its errors printed.  A sweep's
    axes must be finite."""
    from picc.campaign.spec import load_campaign
    if not Path(path).is_file():
        print(f"{path}:1:1: error[C0001]: no such campaign file", file=sys.stderr)
        return None, 2
    diags, sources = Diagnostics(), SourceMap()
    c = load_campaign(path, diags, sources, sweep=cmd == "sweep")
    if c is None and as_json:
        from picc.cli.jsonout import failed
        failed("campaign", path, diags.sorted())
    elif diags.items:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
    return c, 0 if c is not None else 1


class Progress:
    """A progress bar on a terminal (stderr, tqdm), counting runs."""

    def __init__(self, total: int, done: int, enabled: bool, desc: str) -> None:
        self.bar = None
        if enabled and sys.stderr.isatty():
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=done, unit="run", desc=desc,
                                file=sys.stderr, leave=False)
            except ImportError:
                pass

    def tick(self, failed: bool) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def engine_client(args: argparse.Namespace, base: Any = None) -> Any:
    """A context manager giving the Dask client (None for --workers 0); ``base``,
    the campaign's, warms the embedded cluster's workers (engine.cluster)."""
    from contextlib import nullcontext

    from picc.campaign.engine import cluster
    if args.workers == 0:
        return nullcontext(None)
    return cluster(args.workers, args.scheduler, base)


def run(args: argparse.Namespace) -> int:
    from picc.campaign import aggregate
    from picc.campaign.engine import (
        Recorder,
        Stopped,
        base_of,
        execute,
        read_records,
        table,
        write_table,
    )
    from picc.cli.interrupt import graceful

    bad = check_engine_args(args, "sweep")
    if bad:
        print(bad, file=sys.stderr)
        return 2
    c, rc = load(args.campaign, "sweep", as_json=args.json)
    if c is None:
        return rc
    out = Path(args.out) if args.out else Path("out") / c.name
    runs = c.runs()
    recs = read_records(out)
    done = {k for k, r in recs.items() if r.get("status") in ("ok", "error")}
    todo = [r for r in runs if r.key not in done]
    resumed = len(runs) - len(todo)
    if resumed and not args.json:
        print(f"resuming: {resumed} of {len(runs)} runs already done in {out}/", file=sys.stderr)
    progress = Progress(len(runs), resumed, not (args.no_progress or args.json), c.name)
    recorder = Recorder(out)

    def record(rec: dict[str, Any]) -> None:
        recorder(rec)
        recs[rec["key"]] = rec
        progress.tick(rec.get("status") != "ok")

    interrupted = False
    try:
        if todo:
            base = base_of(c)
            with graceful() as stop, engine_client(args, base) as client:
                execute(base, todo, client, record, stop=stop)
    except (KeyboardInterrupt, Stopped):
        interrupted = True
    except OSError as e:          # the scheduler cannot be reached
        progress.close()
        recorder.close()
        print(f"picc sweep: cannot reach the cluster at {args.scheduler}: {e}", file=sys.stderr)
        return 1
    finally:
        progress.close()
        recorder.close()
    cols, rows = table(c, runs, recs)
    if interrupted:
        left = sum(1 for r in runs if recs.get(r.key, {}).get("status") not in ("ok", "error"))
        print(f"picc sweep: interrupted with {left} of {len(runs)} runs to do; the same "
              "command again resumes", file=sys.stderr)
        write_table(out, cols, rows)
        return 130
    write_table(out, cols, rows)
    report = aggregate.text(c, cols, rows)
    (out / "report.txt").write_text(report + "\n", encoding="utf-8")
    figs = aggregate.plots(c, cols, rows, out)
    try:
        if args.json:
            statuses = [row[cols.index("status")] for row in rows]
            print(json.dumps({"campaign": c.name, "out": str(out), "runs": len(runs),
                              "ran": len(todo), "resumed": resumed,
                              "ok": statuses.count("ok"),
                              "failed": len(runs) - statuses.count("ok"),
                              "files": ["results.parquet", "results.csv", "runs.jsonl",
                                        "report.txt", *figs]}, indent=2))
        else:
            print(report)
            print(f"  wrote {out}/: results.parquet, results.csv, runs.jsonl, report.txt"
                  + "".join(f", {f}" for f in figs))
        sys.stdout.flush()
    except BrokenPipeError:
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0
