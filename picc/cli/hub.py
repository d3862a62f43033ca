"""``picc hub``: serve a CAN bus over TCP for ``picc run`` processes on one machine.

Every frame one client sends reaches every other client (python-can interface
``picc-tcp``, channel ``HOST:PORT``).  It binds to 127.0.0.1 by default and
runs until SIGINT/SIGTERM or ``--duration``; ``--port 0`` picks a free port
(printed).  docs/run.md."""

from __future__ import annotations

import argparse
import json
import sys
import time

from picc.can.tcpbus import DEFAULT_PORT


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("hub", help="serve a CAN bus over TCP (127.0.0.1) for picc run "
                       "processes (python-can interface picc-tcp)", description=__doc__)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: at SIGINT/SIGTERM)")
    p.add_argument("--json", action="store_true", help="print the final counts as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from picc.can.tcpbus import Hub
    from picc.cli import interrupt

    if not 0 <= args.port < 65536:
        print(f"picc hub: --port must be in 0..65535 (got {args.port})", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print("picc hub: --duration must be > 0", file=sys.stderr)
        return 2
    try:
        hub = Hub(args.host, args.port)
    except OSError as e:
        print(f"picc hub: cannot listen on {args.host}:{args.port}: {e.strerror or e}",
              file=sys.stderr)
        return 1
    host, port = hub.address
    print(f"picc hub: serving a CAN bus on {host}:{port} (python-can interface 'picc-tcp', "
          f"channel '{host}:{port}')", flush=True)
    end = None if args.duration is None else time.monotonic() + args.duration
    with interrupt.graceful() as stop:
        hub.serve_forever(lambda: stop.is_set() or (end is not None and time.monotonic() > end))
    st = hub.stats
    if args.json:
        print(json.dumps(st.__dict__))
    else:
        print(f"picc hub: {st.clients_seen} clients, {st.frames} frames in, {st.deliveries} "
              f"deliveries, {st.bad_records} bad records dropped, {st.dropped_clients} clients "
              "dropped")
    return 0
