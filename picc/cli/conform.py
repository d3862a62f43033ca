"""``picc conform CAN_LOG --spec SPEC --scenario TOML``: are the log's π-level
messages a path of the model?  Each bus of the log (one per CAN group) is
checked against the scenario's vehicles on it, message by message and
vehicle by vehicle (:mod:`picc.verify.conformance`).  Exit 0: the log
conforms; 1: it diverges (the first message the model cannot make is
printed, in spec terms) or the spec has errors; 2: usage, an unreadable log
or scenario, or no verdict because a vehicle's set of states reached
``--limit``.  On a terminal a progress bar (messages) shows on stderr;
``--no-progress`` and ``--json`` switch it off."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from picc.cli.jsonout import add_json

JSON_HELP = "print the verdict as one JSON document on standard output"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("conform", help="check that a CAN log's π messages are a path of the model",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="CAN_LOG", help="the log (.log candump, .asc, .blf), e.g. "
                   "the can.log of picc simulate --out")
    p.add_argument("--scenario", metavar="TOML", required=True,
                   help="the scenario the log was made with (its vehicles, buses and spec)")
    p.add_argument("--spec", metavar="SPEC.pi", default=None,
                   help="the spec to check against (default: the scenario's)")
    p.add_argument("--limit", type=int, default=20_000, metavar="N",
                   help="most states one vehicle may be in at once before the check gives "
                        "up with no verdict (default: %(default)s)")
    add_json(p, JSON_HELP)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _error(code: str, message: str) -> int:
    print(f"picc conform: error[{code}]: {message}", file=sys.stderr)
    return 2


def instances_of(scenario: Any) -> dict[str, Any]:
    """The verifier's instance of each bus: the scenario's vehicles of one
    CAN group, by address (``v2v0``, ``v2v1``, … as ``picc simulate`` logs them)."""
    from picc.verify.instance import Instance, InstanceError, VehicleSpec
    groups: dict[int, list[Any]] = {}
    for v in scenario.vehicles:
        groups.setdefault(v.group, []).append(v)
    out = {}
    for g, vs in sorted(groups.items()):
        vs.sort(key=lambda v: v.address)
        if [v.address for v in vs] != list(range(1, len(vs) + 1)):
            raise InstanceError(f"group {g}: the verifier numbers a bus's vehicles 1..{len(vs)}; "
                                f"the scenario's addresses are {[v.address for v in vs]}")
        addr = {v.name: v.address for v in vs}
        out[f"v2v{g}"] = Instance(tuple(
            VehicleSpec(v.address, v.role, addr.get(v.leader) if v.leader else None)
            for v in vs), f"group {g}")
    return out


class _Bar:
    def __init__(self, total: int) -> None:
        from tqdm import tqdm
        self.bar = tqdm(total=total, desc="conform", unit=" msg", file=sys.stderr, leave=False,
                        dynamic_ncols=True)

    def __call__(self, done: int, total: int) -> None:
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def render(report: Any, log: str) -> str:
    r = report
    head = (f"{log}: {r.messages} π messages on {r.buses} bus{'es' if r.buses != 1 else ''}, "
            f"{r.vehicles} vehicles, {r.seconds:.2f} s")
    d = r.divergence
    if d is None and r.complete:
        return f"{head}\n  conforms: every message is a step of the model"
    if d is None:
        return (f"{head}\n  unknown: a vehicle could be in more than the --limit of states "
                f"(checked {r.checked} of {r.messages} messages)")
    m = d.message
    bus = f" on {m.bus}" if m.bus else ""
    out = [head, f"  DIVERGES at message {m.index}{bus} (t = {m.time:.3f} s): {m.describe()}",
           f"  vehicle {d.vehicle} ({d.role}): {d.reason}"]
    if d.waiting:
        out.append("  its threads may be at: " + "; ".join(d.waiting))
    if d.expected:
        out.append("  it could put on the bus: " + "; ".join(d.expected))
    elif m.kind == "send" and d.vehicle == m.src:
        out.append("  it has nothing to put on the bus here")
    out.append(f"  the {r.checked} messages before it are a path of the model")
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    from picc.can.logs import SUFFIXES, LogError, read_frames
    from picc.diagnostics import Diagnostics, SourceMap, render_all
    from picc.paths import path_problem
    from picc.sim.scenario import load_scenario
    from picc.verify.conformance import ConformError, bus_messages_by_bus, check_buses
    from picc.verify.instance import InstanceError

    if args.limit < 1:
        return _error("V0004", "--limit must be at least 1")
    for path, what in ((args.log, "a CAN log"), (args.scenario, "a scenario")):
        problem = path_problem(path, what)
        if problem is not None:
            return _error(problem[0], f"{path}: {problem[1]}")
    if Path(args.log).suffix.lower() not in SUFFIXES:
        return _error("V0011", f"{args.log}: not a CAN log picc reads ({', '.join(SUFFIXES)})")
    diags, sources = Diagnostics(), SourceMap()
    scenario = load_scenario(args.scenario, diags, sources)
    if scenario is None or diags.has_errors:
        if args.json:                   # the convention of picc.cli.jsonout
            from picc.cli.jsonout import failed
            failed("scenario", args.scenario, diags.sorted())
        else:
            print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 2
    try:
        instances = instances_of(scenario)
    except InstanceError as e:
        return _error("V0001", f"{args.scenario}: {e}")
    spec = args.spec or scenario.spec_path
    from picc.cli.instance_args import load_for
    table: Any = None
    for inst in instances.values():
        table = load_for(spec, inst, "conform", as_json=args.json)
        if isinstance(table, int):
            return table
    try:
        frames = read_frames(args.log)
    except LogError as e:
        return _error("V0011", f"{args.log}:{e.line}:{e.column}: {e.message}")
    except Exception as e:  # noqa: BLE001 - python-can's .asc/.blf readers raise many kinds
        return _error("V0011", f"{args.log}: cannot read the log ({type(e).__name__}: {e})")
    from picc.verify.model import Model
    try:
        messages = bus_messages_by_bus(frames)
    except ConformError as e:
        return _error("V0012", f"{args.log}: {e}")
    total = sum(len(m) for m in messages.values())
    bar = _Bar(total) if sys.stderr.isatty() and not (args.json or args.no_progress) else None
    try:
        report = check_buses(Model(table), instances, messages, limit=args.limit, progress=bar)
    except ConformError as e:
        return _error("V0012", f"{args.log}: {e}")
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        doc = {"log": args.log, "spec": spec, "scenario": args.scenario, **report.to_json()}
        print(json.dumps(doc, indent=2))
    else:
        print(render(report, args.log))
    if report.conforms is None:
        return 2
    return 0 if report.conforms else 1
