"""``picc export --promela SPEC.pi --instance STR [-o FILE]``: the instance as a
Promela model for SPIN (see ``picc/verify/promela.py`` for what it models).
Check it with ``spin -a FILE && gcc -DSAFETY -o pan pan.c && ./pan``."""

from __future__ import annotations

import argparse
import sys

from picc.cli.instance_args import (
    add_assume_never,
    load_for,
    read_faults,
    read_instance,
    with_assumptions,
)
from picc.verify.promela import ExportError, export_promela


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("export", help="export an instance of a spec to another tool's language",
                       description="Write the model the verifier explores, for an instance of the "
                       "spec, in another tool's language: Promela for SPIN (docs/verifier.md).")
    p.add_argument("--promela", action="store_true", required=True,
                   help="write Promela for SPIN (the only format so far)")
    p.add_argument("spec", metavar="SPEC.pi", help="the spec to export")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--instance", metavar="STR", default="Leader, Follower x2, Joiner",
                   help='vehicles and roles, e.g. "Leader, Follower x2, Joiner@2 x2" '
                        "(default: %(default)s)")
    g.add_argument("--scenario", metavar="TOML", help="take the vehicles from a scenario file")
    p.add_argument("--services", choices=("rule", "any"), default="rule",
                   help="answer join_ok by the join rule (default) or with every possible answer")
    p.add_argument("--pool", type=int, metavar="N", help="number of fresh channels, shared out equally among the vehicles (default: estimated)")
    p.add_argument("--faults", metavar="LIST", default="",
                   help="carry faults into the model: loss, crash or loss,crash")
    add_assume_never(p)
    p.add_argument("-o", "--output", metavar="FILE", help="write here instead of standard output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    instance = read_instance(args, "export")
    if instance is None:
        return 2
    if args.pool is not None and not 1 <= args.pool <= 250:
        print("picc export: error[V0004]: --pool must be 1..250 (SPIN has 255 channels)",
              file=sys.stderr)
        return 2
    faults = read_faults(args.faults, "export")
    if faults is None:
        return 2
    table = load_for(args.spec, instance, "export")
    if isinstance(table, int):
        return table
    assumed = with_assumptions(args, instance, table, "export")
    if assumed is None:
        return 2
    instance = assumed
    try:
        text = export_promela(table, instance, services=args.services, pool=args.pool,
                              faults=faults)
    except ExportError as e:
        print(f"picc export: error[V0005]: {e}", file=sys.stderr)
        return 1
    if args.output:
        try:
            with open(args.output, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as e:
            print(f"picc export: error[V0006]: cannot write {args.output}: {e.strerror or e}",
                  file=sys.stderr)
            return 2
    else:
        sys.stdout.write(text)
    return 0
