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


def _fail(code: str, path: str, message: str) -> int:
    diags = Diagnostics()
    diags.error(code, message, Span(path, 1, 1, 1, 1))
    print(render_all(diags.items, SourceMap()), file=sys.stderr)
    return 1


def _inputs(log: str, dbc: str | None) -> tuple[list, object] | int:
    from picc.can.dbc import load_dbc
    from picc.can.logs import SUFFIXES, read_frames

    if not Path(log).is_file():
        return _fail("F0001", log, "no such file")
    if Path(log).suffix.lower() not in SUFFIXES:
        return _fail("E0510", log, f"not a CAN log picc reads ({', '.join(SUFFIXES)})")
    db = None
    if dbc is not None:
        if not Path(dbc).is_file():
            return _fail("F0001", dbc, "no such file")
        try:
            db = load_dbc(dbc)
        except Exception as e:  # noqa: BLE001 - cantools raises many kinds
            return _fail("E0511", dbc, f"cannot read the DBC: {e}")
    try:
        frames = read_frames(log)
    except Exception as e:  # noqa: BLE001 - python-can readers raise many kinds
        return _fail("E0510", log, f"cannot read the log: {e}")
    return frames, db


def run_decode(args: argparse.Namespace) -> int:
    from picc.can.logs import decode_frames

    got = _inputs(args.log, args.dbc)
    if isinstance(got, int):
        return got
    frames, db = got
    unknown = 0
    out = sys.stdout
    for frame, name, sig in decode_frames(frames, db):  # type: ignore[arg-type]
        head = f"({frame.timestamp:.6f}) {frame.arbitration_id:08X} [{len(frame.data)}]"
        if name is None:
            unknown += 1
            out.write(f"{head} {bytes(frame.data).hex(' ').upper()}  (not in the DBC)\n")
            continue
        fields = ", ".join(f"{k}: {v}" for k, v in sig.items())
        sa, ps = frame.arbitration_id & 0xFF, frame.arbitration_id >> 8 & 0xFF
        out.write(f"{head} {name} SA={sa} PS={ps} {{{fields}}}\n")
    print(f"{len(frames)} frames, {unknown} not in the DBC", file=sys.stderr)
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
