"""``picc verify SPEC.pi``: explore every interleaving of an instance and check
its properties.  Exit 0: every property holds; 1: one fails (its counterexample
is printed) or the spec has errors; 2: usage, or a property is unknown because
the state limit or the memory bound was reached.  On a terminal a progress
bar (tqdm, on stderr: states, states/s, depth, memory) shows how far the
search is; ``--no-progress`` and ``--json`` switch it off."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from picc.cli.instance_args import (
    add_assume_never,
    load_for,
    read_faults,
    read_instance,
    with_assumptions,
)
from picc.cli.main import leave_to_exit
from picc.verify.explore import Options, Progress
from picc.verify.properties import PropertyError
from picc.verify.run import properties_for, render_report, run_verify


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("verify", help="verify a spec's protocol over an instance",
                       description="Explore every interleaving of an instance of the spec (its "
                       "vehicles and roles) and check the protocol's properties: no deadlock, "
                       "exclusive cooperation, no orphan message and your own (docs/verifier.md). "
                       "Exit 0 all hold, 1 one fails (with a counterexample), 2 unknown or usage.")
    p.add_argument("spec", metavar="SPEC.pi", help="the spec to verify")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--instance", metavar="STR", default="Leader, Follower x2, Joiner",
                   help='vehicles and roles, e.g. "Leader, Follower x2, Joiner@2 x2" '
                        "(default: %(default)s)")
    g.add_argument("--scenario", metavar="TOML", help="take the vehicles from a scenario file")
    p.add_argument("--property", action="append", metavar="NAME",
                   help="check only this property (repeatable)")
    p.add_argument("--props", metavar="FILE", help="user properties (default: SPEC.props if present)")
    p.add_argument("--max-states", type=int, default=2_000_000, metavar="N",
                   help="stop with verdict unknown (exit 2) after N distinct states "
                        "(default: %(default)s)")
    p.add_argument("--max-memory", type=int, default=None, metavar="MB",
                   help="stop with verdict unknown (exit 2) beyond this resident memory "
                        "(default: half the machine's memory, at most 80%% of what is free)")
    p.add_argument("--services", choices=("rule", "any"), default="rule",
                   help="answer join_ok by the join rule (default) or with every possible answer")
    p.add_argument("--faults", metavar="LIST", default="",
                   help="faults to consider: loss (broadcasts miss vehicles, offers are lost "
                        "for good), crash (a vehicle stops for good), or loss,crash")
    add_assume_never(p)
    p.add_argument("--no-symmetry", action="store_true", help="switch symmetry reduction off")
    p.add_argument("--no-por", action="store_true", help="switch partial-order reduction off")
    p.add_argument("--json", action="store_true",
                   help="print the report as JSON (no progress bar)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--counterexample", metavar="FILE",
                   help="write every failing property's counterexample here as JSON "
                        "(the spec, instance and faults, and per property its steps, for "
                        "people and as data for picc replay)")
    p.add_argument("--schedule", choices=("interleaving", "periodic"), default="interleaving",
                   help="interleaving (default): every order of single steps; periodic: the "
                        "runtime's control periods, one vehicle's whole period a step, so "
                        "that a counterexample is a run the generated controllers make "
                        "(picc replay runs them through it)")
    p.set_defaults(func=run)


class _Bar:
    """The search's progress on a terminal: a tqdm counter of states on stderr."""

    def __init__(self) -> None:
        from tqdm import tqdm
        self.bar = tqdm(desc="verifying", unit=" states", unit_scale=True, file=sys.stderr,
                        leave=False, dynamic_ncols=True)

    def __call__(self, p: Progress) -> None:
        self.bar.update(p.states - self.bar.n)
        self.bar.set_postfix_str(f"depth {p.depth:,}, {p.rss_mb:,.0f} MB", refresh=True)

    def close(self) -> None:
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    instance = read_instance(args, "verify")
    if instance is None:
        return 2
    if args.max_states < 1:
        print("picc verify: error[V0004]: --max-states must be at least 1", file=sys.stderr)
        return 2
    faults = read_faults(args.faults, "verify")
    if faults is None:
        return 2
    if faults and args.schedule == "periodic":
        print("picc verify: error[V0013]: --schedule periodic does not consider faults yet; "
              "drop --faults or use the interleaving schedule", file=sys.stderr)
        return 2
    table = load_for(args.spec, instance, "verify", as_json=args.json)
    if isinstance(table, int):
        return table
    assumed = with_assumptions(args, instance, table, "verify")
    if assumed is None:
        return 2
    instance = assumed
    from picc.verify.model import Model
    try:
        props = properties_for(Model(table), instance, args.spec, args.props, args.property,
                               faults)
    except PropertyError as e:
        print(f"picc verify: error[V0003]: {e}", file=sys.stderr)
        return 2
    if args.max_memory is not None and args.max_memory < 1:
        print("picc verify: error[V0004]: --max-memory must be at least 1 (MB)", file=sys.stderr)
        return 2
    bar = _Bar() if sys.stderr.isatty() and not (args.json or args.no_progress) else None
    opts = Options(symmetry=not args.no_symmetry, por=not args.no_por,
                   max_states=args.max_states, services=args.services,
                   max_memory_mb=args.max_memory, progress=bar, faults=faults,
                   schedule=args.schedule)
    try:
        report = run_verify(table, instance, props, opts, args.spec)
        # the states and the explorer's caches (millions of objects) are freed
        # by the process's end, not object by object and by a last collection
        # of the garbage collector (a fifth of the CPU of a run of a few seconds)
        leave_to_exit(report)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        print(render_report(report))
    if args.counterexample and not _write_counterexamples(report, args.counterexample, table):
        return 2
    if report.failed:
        return 1
    if not report.ok:
        return 2
    return 0


def _write_counterexamples(report: Any, path: str, table: Any) -> bool:
    """The failing properties of ``report`` with their steps, as JSON in
    ``path`` (written whole or not at all); False, with V0006, if it cannot be.
    Beside the steps people read, each has its steps as data (``steps``,
    :mod:`picc.verify.cexfile`), and the file the schedule and the spec's digest."""
    from picc.diagnostics import Diagnostics
    from picc.driver import read_text
    from picc.verify.cexfile import encode, spec_digest
    data = report.to_json()
    text = read_text(report.spec, Diagnostics())
    labels = {v.name: v.labels for v in report.verdicts}
    data = {k: data[k] for k in ("spec", "instance", "faults", "complete")} | {
        "vehicles": [{"addr": v.addr, "role": v.role, "leader": v.leader, "join": v.join}
                     for v in report.instance.vehicles],
        "schedule": report.options.schedule,
        "spec_sha256": spec_digest(text or ""),
        "counterexamples": [{k: p[k] for k in ("name", "text", "reason", "counterexample")}
                            | {"steps": [encode(table, lab) for lab in labels[p["name"]]]}
                            for p in data["properties"] if p["verdict"] == "fails"]}
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except OSError as e:
        print(f"picc verify: error[V0006]: cannot write {path}: {e.strerror or e}",
              file=sys.stderr)
        try:
            os.remove(tmp)
        except OSError:
            pass
        return False
    return True
