"""``picc can``: read the CAN logs of a run.

* ``picc can decode LOG --dbc FILE`` prints every frame decoded with the DBC
  (IDs matched with the source/destination address masked off);
* ``picc can msc LOG [--dbc FILE] [--run SUMMARY] [--from S] [--to S]
  [--png OUT] [--mermaid OUT]`` draws the π-level message sequence chart:
  text on stdout, PNG pages through matplotlib, a Mermaid sequence diagram.
  Lifelines are named as the scenario names the vehicles, from the run's
  ``summary.json`` (beside the log unless ``--run`` names it).

Logs: candump ``.log``, Vector ``.asc`` / ``.blf`` (docs/can.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from picc.cli.jsonout import add_json, emit
from picc.diagnostics import Diagnostics, SourceMap, Span, render_all
from picc.paths import USAGE_CODES, path_problem


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("can", help="decode CAN logs and draw message sequence charts",
                       description="Read CAN logs of picc's frames (candump .log, Vector .asc or "
                       ".blf): decode them with a DBC, or draw the π-level messages as a sequence "
                       "chart.")
    can_sub = p.add_subparsers(dest="can_command", metavar="ACTION")
    d = can_sub.add_parser("decode", help="print a log's frames decoded with a DBC",
                               description="Print every frame of a CAN log with the message and "
                               "signals the DBC gives it, or why it could not be decoded; "
                               "undecodable frames are counted, never fatal.")
    d.add_argument("log", metavar="LOG", help="the CAN log (.log, .asc or .blf)")
    d.add_argument("--dbc", required=True, metavar="FILE", help="the spec's DBC (picc compile)")
    add_json(d, help="print the frames as JSON: each with its time, ID, data and either its "
                     "message and signals or why it was not decoded")
    d.set_defaults(func=run_decode)
    m = can_sub.add_parser("msc", help="the π-level message sequence chart of a log",
                           description="Draw the π-level messages of a CAN log: one lifeline "
                           "per vehicle, an arrow per offer, taken and broadcast.")
    m.add_argument("log", metavar="LOG", help="the CAN log (.log, .asc or .blf)")
    m.add_argument("--dbc", metavar="FILE", help="the spec's DBC (default: picc's fixed "
                   "layout of π frames)")
    m.add_argument("--run", metavar="SUMMARY", help="the run's summary.json, for the vehicles' "
                   "names and the lifelines of those that sent nothing (default: summary.json "
                   "beside the log, if there is one)")
    m.add_argument("--from", dest="t_from", type=float, metavar="S",
                   help="only messages at or after S seconds")
    m.add_argument("--to", dest="t_to", type=float, metavar="S",
                   help="only messages at or before S seconds")
    m.add_argument("--png", metavar="OUT", help="also draw the chart into PNG pages "
                   "(OUT, or OUT-1.png, OUT-2.png... past 60 rows a page)")
    m.add_argument("--mermaid", metavar="OUT", help="also write the chart as a Mermaid "
                   "sequence diagram (text)")
    add_json(m, help="print the chart as JSON (its lifelines and events) instead of text")
    m.set_defaults(func=run_msc)
    def usage(args: argparse.Namespace) -> int:
        p.print_help(sys.stderr)
        return 2

    p.set_defaults(func=usage)


def _fail(code: str, message: str, path: str, line: int = 1, col: int = 1) -> int:
    diags = Diagnostics()
    diags.error(code, message, Span(path, line, col, line, col + 1))
    print(render_all(diags.items, SourceMap()), file=sys.stderr)
    return 2 if code in USAGE_CODES else 1


def _inputs(log: str, dbc: str | None) -> tuple[list, object] | int:
    from picc.can.dbc import load_dbc
    from picc.can.logs import SUFFIXES, LogError, read_frames

    problem = path_problem(log, "a CAN log")
    if problem is not None:
        return _fail(*problem, path=log)
    if Path(log).suffix.lower() not in SUFFIXES:
        return _fail("E0510", f"not a CAN log picc reads ({', '.join(SUFFIXES)})", log)
    db = None
    if dbc is not None:
        problem = path_problem(dbc, "a DBC file")
        if problem is not None:
            return _fail(*problem, path=dbc)
        try:
            db = load_dbc(dbc)
        except Exception as e:  # noqa: BLE001 - cantools raises many kinds
            return _fail("E0511", f"cannot read the DBC: {e}", dbc)
    try:
        frames = read_frames(log)
    except LogError as e:
        return _fail("E0512", e.message, log, e.line, e.column)
    except Exception as e:  # noqa: BLE001 - python-can's .asc/.blf readers raise many kinds
        return _fail("E0510", f"cannot read the log ({type(e).__name__}: {e})", log)
    return frames, db


def run_decode(args: argparse.Namespace) -> int:
    from picc.can.logs import decode_one

    got = _inputs(args.log, args.dbc)
    if isinstance(got, int):
        return got
    frames, db = got
    unknown = 0
    out = sys.stdout
    rows: list[dict[str, object]] = []
    for frame in frames:
        name, sig, why = decode_one(db, frame)  # type: ignore[arg-type]
        sa, ps = frame.arbitration_id & 0xFF, frame.arbitration_id >> 8 & 0xFF
        if args.json:
            row: dict[str, object] = {"t_s": frame.timestamp, "id": f"{frame.arbitration_id:08X}",
                                      "data": bytes(frame.data).hex().upper()}
            row.update({"message": name, "source": sa, "ps": ps, "signals": sig}
                       if name is not None else {"error": why})
            rows.append(row)
            unknown += name is None
            continue
        head = f"({frame.timestamp:.6f}) {frame.arbitration_id:08X} [{len(frame.data)}]"
        if name is None:
            unknown += 1
            out.write(f"{head} {bytes(frame.data).hex(' ').upper()}  ({why})\n")
            continue
        fields = ", ".join(f"{k}: {v}" for k, v in sig.items())
        out.write(f"{head} {name} SA={sa} PS={ps} {{{fields}}}\n")
    if args.json:
        emit({"log": args.log, "dbc": args.dbc, "count": len(frames), "not_decoded": unknown,
              "frames": rows})
    else:
        print(f"{len(frames)} frames, {unknown} not decoded with the DBC", file=sys.stderr)
    return 0


def _run_vehicles(log: str, summary: str | None) -> tuple[list[int] | None, dict[int, str]] | int:
    """The lifelines (every vehicle of the run, in the scenario's order) and their names."""
    import json
    path = Path(summary) if summary else Path(log).with_name("summary.json")
    if not path.exists():
        if summary:
            return _fail("F0001", "no such file (the run's summary.json)", summary)
        return None, {}
    try:
        vehicles = json.loads(path.read_text(encoding="utf-8"))["per_vehicle"]
        first = min(v["group"] for v in vehicles)
        mine = [v for v in vehicles if v["group"] == first]   # the log's first V2V bus
        return [int(v["address"]) for v in mine], {int(v["address"]): str(v["name"])
                                                   for v in mine}
    except (OSError, ValueError, KeyError, TypeError) as e:
        return _fail("E0513", f"not a run summary picc wrote ({type(e).__name__}: {e})",
                     str(path))


def _chart_title(log: str, summary: str | None) -> str:
    """``<scenario>: π messages (<log>)`` when the run's summary names the
    scenario, else the log's file name."""
    import json
    path = Path(summary) if summary else Path(log).with_name("summary.json")
    try:
        scenario = json.loads(path.read_text(encoding="utf-8"))["scenario"]
    except (OSError, ValueError, KeyError, TypeError):
        return Path(log).name
    return f"{scenario}: π messages ({Path(log).name})"


def run_msc(args: argparse.Namespace) -> int:
    from picc.can.logs import pi_events
    from picc.can.msc import render_mermaid, render_png, render_text

    got = _inputs(args.log, args.dbc)
    if isinstance(got, int):
        return got
    frames, db = got
    run = _run_vehicles(args.log, args.run)
    if isinstance(run, int):
        return run
    lanes, names = run
    title = _chart_title(args.log, args.run)
    events = [e for e in pi_events(frames, db)  # type: ignore[arg-type]
              if (args.t_from is None or e.time >= args.t_from)
              and (args.t_to is None or e.time <= args.t_to)]
    if lanes is not None:
        lanes += sorted({e.src for e in events} - set(lanes))
    if not events and frames and args.dbc is None and not args.json:
        print(f"note: no π message in the {len(frames)} frames with picc's fixed layout; a run "
              "with [can] security sends longer frames: pass its DBC (--dbc can.dbc, beside "
              "the log)", file=sys.stderr)
    if not args.json:
        sys.stdout.write(render_text(events, lanes, names=names))
    files: list[str] = []
    if args.png:
        chart = render_png(events, args.png, lanes, title=title, names=names)
        files += chart.files
        if not args.json:
            print(f"wrote {', '.join(chart.files)}", file=sys.stderr)
    if args.mermaid:
        Path(args.mermaid).write_text(render_mermaid(events, lanes, names, title),
                                      encoding="utf-8")
        files.append(args.mermaid)
        if not args.json:
            print(f"wrote {args.mermaid}", file=sys.stderr)
    if args.json:
        shown = lanes if lanes is not None else sorted({e.src for e in events}
                                                       | {e.dst for e in events if e.dst is not None})
        emit({"log": args.log,
              "lifelines": [{"address": a, "name": names.get(a, f"V{a}")} for a in shown],
              "events": [{"t_s": e.time, "kind": e.kind, "from": e.src, "to": e.dst,
                          "label": e.label, "copies": e.copies, "acked_s": e.acked}
                         for e in events],
              "files": files})
    return 0
