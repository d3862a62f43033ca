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
    p.add_argument("scenario", metavar="SCENARIO.toml",
                   help="the scenario to run (docs/simulator.md, \"Scenarios\")")
    p.add_argument("--out", metavar="DIR", help="write the trace (CSV), the CAN log "
                   "(candump .log), the summary (JSON) and plots (PNG) to DIR")
    p.add_argument("--can-format", choices=("log", "asc", "blf"), default="log",
                   help="the CAN log's format with --out: candump .log (default), "
                   "Vector .asc or .blf")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (no progress bar)")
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


def _out_problem(out: Path) -> str | None:
    """Why ``--out`` cannot take the run's files, found before the run."""
    from picc.paths import path_problem
    problem = path_problem(str(out), "a folder")
    if problem is None:
        return "is a file, not a folder"
    code, message = problem
    if code == "F0002":                   # a folder: what --out wants
        return None if os.access(out, os.W_OK) else "the folder is not writable"
    if code == "F0001":
        parent = out.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            return f"{parent} is a file, not a folder"
        return None if os.access(parent, os.W_OK) else f"{parent} is not writable"
    return message


def _write_outputs(out: Path, result: Any, summary: dict[str, Any], sc: Any, ctl: Any,
                   can_format: str) -> None:
    """Every output into a temporary folder beside ``out``, then moved into
    place file by file once all are written: a failure leaves no partial
    output (and what ``out`` held before is replaced only by complete files)."""
    import shutil
    import tempfile

    from picc.sim import plots, report
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name[:32]}-", dir=out.parent))
    try:
        (tmp / "trace.csv").write_text(report.trace_csv(result), encoding="utf-8")
        report.write_can_log(result, tmp / f"can.{can_format}")
        report.write_run_dbc(sc, ctl, tmp / "can.dbc")
        plots.write_all(result, tmp)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        if not out.exists():
            os.rename(tmp, out)
            return
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(args: argparse.Namespace) -> int:
    from picc.paths import path_problem
    from picc.sim import report
    from picc.sim.loop import run as run_loop
    from picc.sim.prepare import prepare
    problem = path_problem(args.scenario, "a scenario")
    if problem is not None:
        code = "S0001" if problem[0] == "F0001" else problem[0]
        message = "no such scenario file" if problem[0] == "F0001" else problem[1]
        print(f"{args.scenario}:1:1: error[{code}]: {message}", file=sys.stderr)
        return 2 if problem[0] in ("F0001", "F0008") else 1
    if args.out is not None:
        why = _out_problem(Path(args.out))
        if why is not None:
            print(f"picc simulate: error: --out {args.out}: {why}", file=sys.stderr)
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
    if prepared is None and args.json:
        from picc.cli.jsonout import failed
        failed("scenario", args.scenario, diags.sorted())
        return 1
    if diags.items:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
    if prepared is None:
        return 1
    sc, ctl = prepared
    duration = args.duration if args.duration is not None else sc.duration_s
    tick, bar = _progress(duration, not (args.no_progress or args.json) and duration >= 5.0)
    try:
        result = run_loop(sc, ctl, seed=args.seed, progress=tick,
                          keep_frames=args.out is not None, duration_s=duration)
    finally:
        if bar is not None:
            bar.close()
    from picc.cli.main import STARTED
    summary = report.summary(result, STARTED)
    if args.out:
        try:
            _write_outputs(Path(args.out), result, summary, sc, ctl, args.can_format)
        except OSError as e:
            print(f"picc simulate: error: cannot write {args.out}: {e.strerror or e} "
                  "(nothing was written there)", file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(report.text(summary))
        if args.out:
            print(f"  wrote {args.out}/: trace.csv, can.{args.can_format}, can.dbc, summary.json, "
                  "gap_speed.png, "
                  f"lateral.png{', joins.png' if result.joins else ''}")
    return 0
