"""``picc simulate SCENARIO.toml``: run a scenario with the spec's generated
controllers in the loop over the simulated CAN buses; print a summary."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from picc.diagnostics import Diagnostics, SourceMap, render_all


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("simulate", help="run a scenario (TOML) with the generated controllers "
                       "in the loop", description=__doc__)
    p.add_argument("scenario", metavar="SCENARIO.toml")
    p.add_argument("--out", metavar="DIR", help="write the trace (CSV), the CAN log "
                   "(candump .log), the summary (JSON) and plots (PNG) to DIR")
    p.add_argument("--can-format", choices=("log", "asc", "blf"), default="log",
                   help="the CAN log's format with --out: candump .log (default), "
                   "Vector .asc or .blf")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="override the scenario's duration [s]")
    p.add_argument("--plant", choices=("bicycle", "sumo"), default=None,
                   help="override the scenario's plant: the bundled bicycle model or SUMO "
                   "(needs the sumo extra: pip install -e '.[sumo]')")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _progress(total: float, enabled: bool) -> tuple[Callable[[float], None] | None, Any]:
    if not enabled or not sys.stderr.isatty():
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=round(total, 2), unit="s", desc="simulating", file=sys.stderr,
               leave=False, bar_format="{desc} {bar} {n:.1f}/{total:.1f} s sim [{elapsed}]")
    state = {"last": 0.0}

    def tick(t: float) -> None:
        if t - state["last"] >= 0.5 or t >= total:
            bar.update(round(t - state["last"], 2))
            state["last"] = t
    return tick, bar


def run(args: argparse.Namespace) -> int:
    from picc.sim import report
    from picc.sim.loop import run as run_loop
    from picc.sim.prepare import prepare

    if not os.path.exists(args.scenario):
        print(f"{args.scenario}:1:1: error[S0001]: no such scenario file", file=sys.stderr)
        return 2
    if args.seed is not None and args.seed < 0:
        print("picc simulate: --seed must be >= 0", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print("picc simulate: --duration must be > 0", file=sys.stderr)
        return 2
    diags = Diagnostics()
    sources = SourceMap()
    prepared = prepare(args.scenario, diags, sources)
    if prepared is not None and args.plant is not None and args.plant != prepared[0].plant:
        from dataclasses import replace

        from picc.sim.scenario import plant_problems
        from picc.sim.sumo import available
        why = available() if args.plant == "sumo" else None
        problems = [msg for _, msg in plant_problems(prepared[0].vehicles, prepared[0].road,
                                                     args.plant)]
        for msg in ([why] if why is not None else []) + problems:
            print(f"picc simulate: --plant {args.plant}: {msg}", file=sys.stderr)
        if why is not None or problems:
            return 2
        prepared = (replace(prepared[0], plant=args.plant), prepared[1])
    if diags.items:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
    if prepared is None:
        return 1
    sc, ctl = prepared
    duration = args.duration if args.duration is not None else sc.duration_s
    tick, bar = _progress(duration, not args.no_progress and duration >= 5.0)
    try:
        result = run_loop(sc, ctl, seed=args.seed, progress=tick,
                          keep_frames=args.out is not None, duration_s=duration)
    finally:
        if bar is not None:
            bar.close()
    from picc.cli.main import STARTED
    summary = report.summary(result, STARTED)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "trace.csv").write_text(report.trace_csv(result), encoding="utf-8")
        report.write_can_log(result, out / f"can.{args.can_format}")
        report.write_run_dbc(sc, ctl, out / "can.dbc")
        from picc.sim import plots
        plots.write_all(result, out)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(report.text(summary))
        if args.out:
            print(f"  wrote {args.out}/: trace.csv, can.{args.can_format}, can.dbc, summary.json, "
                  "gap_speed.png, "
                  f"lateral.png{', joins.png' if result.joins else ''}")
    return 0
