"""``picc check SPEC.pi``: parse and check a spec, print its diagnostics."""

from __future__ import annotations

import argparse
import sys

from picc.cli.jsonout import add_json
from picc.cli.main import leave_to_exit
from picc.diagnostics import render_all, to_json
from picc.driver import check_file
from picc.paths import USAGE_CODES


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("check", help="check a spec and report every problem in it",
                       description="Parse and check a spec (and the files it imports); print every "
                       "diagnostic as path:line:col with the source line.  Exit 0 when it has no "
                       "errors (warnings allowed), 1 when it has, 2 when it cannot be read.")
    p.add_argument("spec", metavar="SPEC.pi", help="the spec to check")
    p.add_argument("--format", choices=("text", "json"), default="text",
                   help="how to print diagnostics (default: text); json is --json")
    add_json(p, help="print the diagnostics as a JSON list on standard output (and nothing "
                     "else there); the same as --format json")
    p.add_argument("--explain-roles", action="store_true",
                   help="print each role's behavior, automaton and the signals derived "
                        "from both (automaton Inputs and Outputs)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.json:
        args.format = "json"
    result = check_file(args.spec)
    leave_to_exit(result)               # its AST is freed by the process's end
    diags = result.diags.sorted()
    if args.format == "json":
        print(to_json(diags))
    elif diags:
        print(render_all(diags, result.sources), file=sys.stderr)
    if args.explain_roles and args.format == "text" and result.program is not None:
        from picc.check.roles import explain_roles

        print(explain_roles(result.program), end="")
    if result.diags.has_errors:
        if any(d.code in USAGE_CODES for d in diags):
            return 2
        return 1
    if args.format == "text":
        n_warn = len(diags)
        print(f"{args.spec}: ok" + (f" ({n_warn} warning{'s' if n_warn != 1 else ''})" if n_warn else ""),
              file=sys.stderr)
    return 0
