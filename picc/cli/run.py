"""``picc run``: one vehicle's generated controller in real time on a python-can bus.

    picc run SCENARIO.toml --vehicle NAME  --observations SOURCE [options]
    picc run SPEC.pi --role ROLE --address N [--leader N] [--param K=V] --observations SOURCE

With a scenario the vehicle's role, address, leader, parameters and control
period come from it; with a spec they are given on the command line (the
control period is then 0.1 s unless ``--period`` says otherwise).  The bus is
any python-can interface (``--interface``, ``--channel``, ``--bitrate``):
``picc-tcp`` (a ``picc hub`` on 127.0.0.1, the default), ``socketcan`` with
``vcan0``...  Stops at ``--duration``, at the end of a replayed trace, or on
SIGINT/SIGTERM; prints what it did, overruns included.  docs/run.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from picc.can.tcpbus import DEFAULT_PORT

DEFAULT_PERIOD_S = 0.1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", help="run one vehicle's generated controller in real time on a "
                       "python-can bus", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="SCENARIO.toml|SPEC.pi",
                   help="a scenario (with --vehicle) or a spec (with --role and --address)")
    who = p.add_argument_group("the vehicle")
    who.add_argument("--vehicle", metavar="NAME", help="with a scenario: the vehicle to run")
    who.add_argument("--role", help="with a spec: the behavior it starts in")
    who.add_argument("--address", type=int, metavar="N", help="with a spec: its bus address "
                     "(0..253)")
    who.add_argument("--leader", type=int, metavar="N", help="with a spec: the leader "
                     "register's address at start")
    who.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="with a spec: an automaton parameter (repeatable)")
    bus = p.add_argument_group("the bus (python-can's names)")
    bus.add_argument("--interface", default="picc-tcp",
                     help="python-can interface (default picc-tcp: a `picc hub`)")
    bus.add_argument("--channel", default=f"127.0.0.1:{DEFAULT_PORT}",
                     help=f"python-can channel (default 127.0.0.1:{DEFAULT_PORT}; vcan0 "
                     "for socketcan)")
    bus.add_argument("--bitrate", type=int, default=None, help="passed to python-can")
    loop = p.add_argument_group("the loop")
    loop.add_argument("--period", type=float, default=None, metavar="S",
                      help="control period [s] (default: the scenario's, else 0.1)")
    loop.add_argument("--duration", type=float, default=None, metavar="S",
                      help="stop after S seconds")
    loop.add_argument("--start-at", default=None, metavar="UNIX_TIME|-",
                      help="time 0 at this wall-clock time (time.time()), shared by "
                      "processes on synchronised clocks; '-': once set up, log 'ready' and "
                      "read the time from stdin (default: at start)")
    loop.add_argument("--delay", type=float, default=0.0, metavar="S",
                      help="first period at time S (time 0 and the grid stay shared; a "
                      "joiner started after the vehicles that must hear its broadcast)")
    loop.add_argument("--observations", required=True, metavar="SOURCE",
                      help="static:NAME=V,...  replay:TRACE.csv  MODULE:FUNCTION")
    loop.add_argument("--replay-speed", type=float, default=1.0, metavar="X",
                      help="replay: trace seconds per second (default 1)")
    loop.add_argument("--commands", default=None, metavar="SINK",
                      help="jsonl:PATH (jsonl:- for stdout) or MODULE:FUNCTION")
    loop.add_argument("--log", default=None, metavar="PATH",
                      help="the π-level events as JSON lines ('-': stderr)")
    p.add_argument("--json", action="store_true", help="print the final report as JSON")
    p.set_defaults(func=run)


def _fail(msg: str, code: int = 2) -> int:
    print(f"picc run: {msg}", file=sys.stderr)
    return code


def _vehicle(args: argparse.Namespace) -> tuple[Any, dict[str, Any]] | int:
    """The compiled controllers and the vehicle's settings, or an exit code."""
    from picc.diagnostics import Diagnostics, SourceMap, render_all

    diags, sources = Diagnostics(), SourceMap()
    if not os.path.exists(args.input):
        return _fail(f"{args.input}: no such file")
    if args.input.endswith(".toml"):
        from picc.sim.prepare import prepare
        if args.role is not None or args.address is not None or args.leader is not None \
                or args.param:
            return _fail("with a scenario the vehicle's role, address, leader and parameters "
                         "come from it: give --vehicle NAME instead")
        prepared = prepare(args.input, diags, sources)
        if diags.items:
            print(render_all(diags.sorted(), sources), file=sys.stderr)
        if prepared is None:
            return 1
        sc, ctl = prepared
        names = [v.name for v in sc.vehicles]
        if args.vehicle not in names:
            return _fail(f"--vehicle: {'give one' if args.vehicle is None else repr(args.vehicle)}"
                         f" of the scenario's vehicles: {', '.join(names)}")
        i = names.index(args.vehicle)
        v = sc.vehicles[i]
        leader = sc.vehicles[names.index(v.leader)].address if v.leader else None
        return ctl, {"role": v.role, "address": v.address, "leader": leader,
                     "params": dict(v.params), "period": sc.control_period_s,
                     "scenario": sc, "name": v.name}
    from picc.sim.compiled import load
    if args.vehicle is not None:
        return _fail("--vehicle names a vehicle of a scenario; with a spec give --role and "
                     "--address")
    loaded = load(args.input, diags, sources)
    if diags.items:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
    if loaded is None:
        return 1
    ctl = loaded
    roles = tuple(ctl.program.behaviors)
    if args.role not in roles:
        return _fail(f"--role: {'give one' if args.role is None else repr(args.role)} of the "
                     f"spec's roles: {', '.join(roles)}")
    if args.address is None:
        return _fail("--address: give the vehicle's bus address (0..253)")
    params: dict[str, float] = {}
    known = {p for a in ctl.program.automata.values() for p in a.params}
    for item in args.param:
        key, sep, val = item.partition("=")
        try:
            if not sep:
                raise ValueError
            params[key] = float(val)
        except ValueError:
            return _fail(f"--param {item!r}: expected NAME=NUMBER")
        if key not in known:
            return _fail(f"--param {key}: not a parameter of the spec's automata (they have: "
                         f"{', '.join(sorted(known)) or 'none'})")
    return ctl, {"role": args.role, "address": args.address, "leader": args.leader,
                 "params": params, "period": DEFAULT_PERIOD_S, "scenario": None, "name": None}


def run(args: argparse.Namespace) -> int:
    for opt in ("period", "duration", "replay_speed"):
        val = getattr(args, opt)
        if val is not None and not val > 0:
            return _fail(f"--{opt.replace('_', '-')} must be > 0 (got {val:g})")
    if not args.delay >= 0:
        return _fail(f"--delay must be >= 0 (got {args.delay:g})")
    start_at: float | None = None
    if args.start_at not in (None, "-"):
        try:
            start_at = float(args.start_at)
        except ValueError:
            return _fail(f"--start-at {args.start_at!r}: a time.time() value or '-'")
    for opt in ("address", "leader"):
        val = getattr(args, opt)
        if val is not None and not 0 <= val <= 253:
            return _fail(f"--{opt} must be a bus address in 0..253 (got {val})")
    got = _vehicle(args)
    if isinstance(got, int):
        return got
    ctl, veh = got
    period = args.period if args.period is not None else veh["period"]

    import can

    from picc.can.endpoint import CanEndpoint
    from picc.cli import interrupt
    from picc.realtime import runner, sources
    from picc.runtime.values import Vid

    ctx = sources.Context(veh["address"], veh["role"], period, veh["name"], veh["scenario"])
    try:
        source = sources.observations(args.observations, ctx, args.replay_speed)
        sink, sink_file = (sources.sink(args.commands, ctx) if args.commands is not None
                           else (None, None))
    except sources.SourceError as e:
        return _fail(str(e))
    log_file = None
    if args.log == "-":
        log_file = sys.stderr
    elif args.log is not None:
        try:
            log_file = open(args.log, "w", encoding="utf-8")  # noqa: SIM115 - closed below
        except OSError as e:
            return _fail(f"--log {args.log}: cannot write: {e.strerror or e}")
    kw: dict[str, Any] = {"bitrate": args.bitrate} if args.bitrate is not None else {}
    try:
        bus = can.Bus(interface=args.interface, channel=args.channel, **kw)
    except can.CanInterfaceNotImplementedError as e:
        return _fail(f"--interface {args.interface}: {e}")
    except (can.CanError, OSError, ValueError) as e:
        return _fail(f"cannot open the bus ({args.interface}, {args.channel}): {e}", 1)
    try:
        endpoint = CanEndpoint(bus, veh["address"], ctl.codec)
        controller = ctl.controller.VehicleController(
            veh["address"], veh["role"], endpoint,
            leader=Vid(veh["leader"]) if veh["leader"] is not None else None,
            params=veh["params"] or None, trace=True)
        duration = args.duration
        if duration is None and isinstance(source, sources.Replay):
            duration = source.end_s
        log = runner.EventLog(log_file)
        if args.start_at == "-":
            log.write({"event": "ready", "vehicle": veh["address"]})
            line = sys.stdin.readline()
            try:
                start_at = float(line)
            except ValueError:
                return _fail(f"--start-at -: expected a time.time() value on stdin, got "
                             f"{line.strip()!r}")
        with interrupt.graceful() as stop:
            report = runner.run(controller, source, period_s=period, stop=stop,
                                duration_s=duration, sink=sink,
                                log=log,
                                endpoint_stats=endpoint.stats.as_dict,
                                start_at=start_at, delay_s=args.delay)
    finally:
        bus.shutdown()
        for f in (sink_file, log_file):
            if f is not None and f is not sys.stderr:
                f.close()
        close = getattr(source, "close", None)
        if callable(close):
            close()
    if duration is not None and report.stopped_by == "duration" \
            and isinstance(source, sources.Replay) and args.duration is None:
        report.stopped_by = "the end of the replay"
    if args.json:
        print(json.dumps(report.as_dict(), indent=2, default=str))
    else:
        print(report.text())
    if report.stopped_by.startswith("error"):
        return _fail(f"stopped by an {report.stopped_by}", 1)
    return 0
