"""``picc``: the entry point.  Exit codes: 0 success, 1 the input has errors, 2 usage."""

from __future__ import annotations

import argparse
import importlib
import sys
import threading
from typing import Sequence

from picc import __version__

# Each is a module of picc.cli with register(subparsers) and run(args) -> int.
SUBCOMMANDS: tuple[str, ...] = (
    "check",
    "fmt",
    "graph",
    "compile",
    "can",
    "simulate",
    "verify",
    "export",
)

EXIT_OK, EXIT_INPUT, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="picc", description="picc, the π-calculus controller compiler")
    parser.add_argument("--version", action="version", version=f"picc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"picc.cli.{name.replace('-', '_')}")
        module.register(sub)
    return parser


def _run(argv: Sequence[str] | None, result: list[int]) -> None:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:   # argparse: --help, --version, usage errors
        result.append(int(e.code) if isinstance(e.code, int) else EXIT_USAGE)
        return
    if args.command is None:
        parser.print_help(sys.stderr)
        result.append(EXIT_USAGE)
        return
    result.append(args.func(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Run picc; deep specs get a large stack, so the run happens on its own thread."""
    sys.setrecursionlimit(100_000)
    threading.stack_size(512 * 1024 * 1024)
    result: list[int] = []
    worker = threading.Thread(target=_run, args=(argv, result))
    worker.start()
    worker.join()
    return result[0] if result else EXIT_INPUT


def main_exit() -> None:
    """Console-script entry point."""
    sys.exit(main())
