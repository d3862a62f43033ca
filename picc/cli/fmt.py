"""``picc fmt SPEC.pi``: print a spec in canonical notation.

Prints to standard output by default; ``--check`` prints nothing and exits 1
when the file is not already in canonical form; ``--write`` rewrites the file
in place.  A spec with syntax errors is not formatted (its diagnostics are
printed and the exit code is 1).  Comments are kept where they were.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.driver import read_text
from picc.fmt import format_spec
from picc.paths import USAGE_CODES
from picc.syntax.parser import parse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("fmt", help="print a spec in canonical notation",
                       description="Print a spec in picc's canonical notation (docs/language.md, "
                       "\"Canonical form\"), comments kept where they were; --check tells whether "
                       "it already is, --write rewrites the file.")
    p.add_argument("spec", metavar="SPEC.pi", help="the spec to format")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true",
                      help="exit 1 if the file is not in canonical form; print nothing")
    mode.add_argument("--write", action="store_true", help="rewrite the file in place")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    diags = Diagnostics()
    sources = SourceMap()
    text = read_text(args.spec, diags)
    if text is not None:
        sources.add(args.spec, text)
        spec = parse(text, args.spec, diags)
    if text is None or diags.has_errors:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 2 if any(d.code in USAGE_CODES for d in diags) else 1
    out = format_spec(spec, text)
    if args.check:
        if out != text:
            print(f"{args.spec}: not in canonical form (run `picc fmt --write {args.spec}`)",
                  file=sys.stderr)
            return 1
        return 0
    if args.write:
        if out != text:
            Path(args.spec).write_text(out, encoding="utf-8")
        return 0
    sys.stdout.write(out)
    return 0
