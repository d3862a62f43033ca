"""``picc can``: read the CAN logs of a run.

* ``picc can decode LOG --dbc FILE`` prints every frame decoded with the DBC
  (IDs matched with the source/destination address masked off);
* ``picc can msc LOG [--dbc FILE] [--png OUT]`` draws the π-level message
  sequence chart (text on stdout, and a PNG through matplotlib).

Logs: candump ``.log``, Vector ``.asc`` / ``.blf`` (docs/can.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from picc.diagnostics import Diagnostics, SourceMap, Span, render_all
from picc.paths import USAGE_CODES, path_problem


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("can", help="decode CAN logs and draw message sequence charts")
    can_sub = p.add_subparsers(dest="can_command", metavar="ACTION")
    d = can_sub.add_parser("decode", help="print a log's frames decoded with a DBC")
    d.add_argument("log", metavar="LOG")
    d.add_argument("--dbc", required=True, metavar="FILE", help="the spec's DBC (picc compile)")
    d.set_defaults(func=run_decode)
    m = can_sub.add_parser("msc", help="the π-level message sequence chart of a log")
    m.add_argument("log", metavar="LOG")
    m.add_argument("--dbc", metavar="FILE", help="the spec's DBC (default: picc's fixed "
                   "layout of π frames)")
    m.add_argument("--png", metavar="OUT", help="also draw the chart into this PNG file")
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
    for frame in frames:
        name, sig, why = decode_one(db, frame)  # type: ignore[arg-type]
        head = f"({frame.timestamp:.6f}) {frame.arbitration_id:08X} [{len(frame.data)}]"
        if name is None:
            unknown += 1
            out.write(f"{head} {bytes(frame.data).hex(' ').upper()}  ({why})\n")
            continue
        fields = ", ".join(f"{k}: {v}" for k, v in sig.items())
        sa, ps = frame.arbitration_id & 0xFF, frame.arbitration_id >> 8 & 0xFF
        out.write(f"{head} {name} SA={sa} PS={ps} {{{fields}}}\n")
    print(f"{len(frames)} frames, {unknown} not decoded with the DBC", file=sys.stderr)
    return 0


def run_msc(args: argparse.Namespace) -> int:
    from picc.can.logs import pi_events
    from picc.can.msc import render_png, render_text

    got = _inputs(args.log, args.dbc)
    if isinstance(got, int):
        return got
    frames, db = got
    events = pi_events(frames, db)  # type: ignore[arg-type]
    sys.stdout.write(render_text(events))
    if args.png:
        render_png(events, args.png, title=Path(args.log).name)
        print(f"wrote {args.png}", file=sys.stderr)
    return 0
