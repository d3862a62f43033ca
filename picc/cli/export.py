"""``picc export --promela SPEC.pi --instance STR [-o FILE]``: the instance as a
Promela model for SPIN (see ``picc/verify/promela.py`` for what it models).
Check it with ``spin -a FILE && gcc -DSAFETY -o pan pan.c && ./pan``."""

from __future__ import annotations

import argparse
import sys

from picc.diagnostics import Diagnostics, render_all
from picc.verify.instance import InstanceError, load_scenario, parse_instance
from picc.verify.promela import ExportError, export_promela
from picc.verify.run import check_roles, load_table


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("export", help="export an instance of a spec to another tool's language")
    p.add_argument("--promela", action="store_true", required=True,
                   help="write Promela for SPIN (the only format so far)")
    p.add_argument("spec", metavar="SPEC.pi")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--instance", metavar="STR", default="Leader, Follower x2, Joiner")
    g.add_argument("--scenario", metavar="TOML")
    p.add_argument("--services", choices=("rule", "any"), default="rule")
    p.add_argument("--pool", type=int, metavar="N", help="number of fresh channels (default: estimated)")
    p.add_argument("-o", "--output", metavar="FILE", help="write here instead of standard output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        instance = load_scenario(args.scenario) if args.scenario else parse_instance(args.instance)
    except InstanceError as e:
        print(f"picc export: error[V0001]: {e}", file=sys.stderr)
        return 2
    if args.pool is not None and not 1 <= args.pool <= 250:
        print("picc export: error[V0004]: --pool must be 1..250 (SPIN has 255 channels)",
              file=sys.stderr)
        return 2
    diags = Diagnostics()
    table, sources = load_table(args.spec, diags)
    if table is None:
        if list(diags):
            print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 2 if any(d.code == "F0001" for d in diags) else 1
    problem = check_roles(table, instance)
    if problem:
        print(f"picc export: error[V0002]: {problem}", file=sys.stderr)
        return 2
    try:
        text = export_promela(table, instance, services=args.services, pool=args.pool)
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
