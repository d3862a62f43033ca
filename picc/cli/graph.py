"""``picc graph SPEC.pi [-o DIR] [--png | --svg]``: Graphviz pictures of a spec.

Writes one DOT file per automaton (``NAME.automaton.dot``) and per behavior
(``NAME.behavior.dot``) into DIR (default ``./<spec stem>-graphs/``).  With
``--png`` or ``--svg`` it also runs Graphviz's ``dot`` on each; without
Graphviz installed it says how to install it and exits 1.  A spec with errors
is not drawn: its diagnostics are printed and the exit code is 1.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from picc.cli.jsonout import add_json, diagnostics, emit
from picc.diagnostics import render_all
from picc.driver import check_file
from picc.graph import graphs
from picc.paths import USAGE_CODES

INSTALL_HINT = ("install Graphviz: `apt-get install graphviz` (Debian, Ubuntu), "
                "`dnf install graphviz` (Fedora), `brew install graphviz` (macOS)")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("graph", help="write Graphviz DOT for each automaton and behavior",
                       description="Write a Graphviz DOT file for each automaton and each behavior "
                       "of a spec into a folder (default ./<spec stem>-graphs/), and with --png "
                       "or --svg the pictures too; the files written are listed on stdout.")
    p.add_argument("spec", metavar="SPEC.pi", help="the spec to draw")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="where to write (default: ./<spec stem>-graphs/)")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--png", action="store_const", const="png", dest="render",
                     help="also render each graph to PNG with dot")
    fmt.add_argument("--svg", action="store_const", const="svg", dest="render",
                     help="also render each graph to SVG with dot")
    add_json(p, help="print what was written as JSON: the spec, its diagnostics and the "
                     "files (graphs and pictures)")
    p.set_defaults(func=run, render=None)


def run(args: argparse.Namespace) -> int:
    result = check_file(args.spec)
    diags = result.diags.sorted()
    doc: dict[str, object] = {"spec": args.spec, "ok": False, "diagnostics": diagnostics(diags),
                              "folder": None, "files": []}
    try:
        return _draw(args, result, diags, doc)
    finally:
        if args.json:
            emit(doc)


def _draw(args: argparse.Namespace, result: object, diags: list, doc: dict) -> int:
    if diags and not args.json:
        print(render_all(diags, result.sources), file=sys.stderr)  # type: ignore[attr-defined]
    if result.program is None or result.diags.has_errors:  # type: ignore[attr-defined]
        if any(d.code in USAGE_CODES for d in diags):
            return 2
        print(f"picc graph: {args.spec} has errors; nothing drawn", file=sys.stderr)
        return 1
    outdir = Path(args.output) if args.output else Path(f"{Path(args.spec).stem}-graphs")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        written = []
        doc["folder"] = str(outdir)
        for name, text in graphs(result.program).items():  # type: ignore[attr-defined]
            path = outdir / name
            path.write_text(text, encoding="utf-8")
            written.append(path)
            doc["files"].append(str(path))
    except OSError as e:
        print(f"picc graph: cannot write to {outdir}: {e.strerror or e}", file=sys.stderr)
        return 1
    if not args.json:
        for path in written:
            print(path)
    if args.render is None:
        doc["ok"] = True
        _wrote(args, outdir, len(written), 0)
        return 0
    dot = shutil.which("dot")
    if dot is None:
        print(f"picc graph: --{args.render} needs Graphviz's `dot`, which is not installed; "
              f"{INSTALL_HINT}.  The DOT files are in {outdir}/.", file=sys.stderr)
        return 1
    for path in written:
        image = path.with_suffix("." + args.render)
        proc = subprocess.run([dot, f"-T{args.render}", "-o", str(image), str(path)],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(f"picc graph: dot failed on {path}: {proc.stderr.strip()}", file=sys.stderr)
            return 1
        doc["files"].append(str(image))
        if not args.json:
            print(image)
    doc["ok"] = True
    _wrote(args, outdir, len(written), len(written))
    return 0


def _wrote(args: argparse.Namespace, outdir: Path, graphs: int, pictures: int) -> None:
    """Say where the files went (on stderr; the paths themselves are on stdout)."""
    if args.json:
        return
    what = f"{graphs} DOT file{'s' if graphs != 1 else ''}"
    if pictures:
        what += f" and {pictures} {args.render.upper()} picture{'s' if pictures != 1 else ''}"
    where = "" if args.output else " (the default folder, ./<spec stem>-graphs/; -o DIR to choose)"
    print(f"picc graph: wrote {what} into {outdir}/{where}", file=sys.stderr)
