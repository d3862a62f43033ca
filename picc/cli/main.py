"""``picc``: the entry point.

Exit codes: 0 success, 1 the input has errors, 2 usage; 130 interrupted
(Ctrl-C: one line on stderr, no traceback); 141 standard output was closed
(``picc ... | head``: the status a shell gives a program stopped by a closed
pipe, with nothing on stderr).
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import os
import sys
import threading
import time
from collections.abc import Sequence

from picc import __version__
from picc.cli import interrupt

# Each is a module of picc.cli with register(subparsers) and run(args) -> int.
SUBCOMMANDS: tuple[str, ...] = (
    "check",
    "fmt",
    "graph",
    "compile",
    "can",
    "simulate",
    "verify",
    "conform",
    "replay",
    "export",
    "run",
    "hub",
    "sweep",
    "falsify",
)

EXIT_OK, EXIT_INPUT, EXIT_USAGE = 0, 1, 2
EXIT_INTERRUPTED = 130          # 128 + SIGINT
EXIT_CLOSED_PIPE = 141          # 128 + SIGPIPE
STARTED = time.perf_counter()   # when picc's own start-up began (``startup_s``)

# How long an interrupted command may take to unwind (close its progress bar,
# its files) before picc exits without it.
_UNWIND_S = 2.0


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` (a subcommand's name) the other subcommands'
    modules are not imported (each pulls in its own part of picc)."""
    parser = argparse.ArgumentParser(
        prog="picc", description="picc, the π-calculus controller compiler")
    parser.add_argument("--version", action="version", version=f"picc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        if only is not None and name != only:
            continue
        module = importlib.import_module(f"picc.cli.{name.replace('-', '_')}")
        module.register(sub)
    return parser


def _run(argv: Sequence[str] | None, result: list[int], done: threading.Event) -> None:
    try:
        _command(argv, result)
    finally:
        done.set()


def _command(argv: Sequence[str] | None, result: list[int]) -> None:
    args_list = list(sys.argv[1:] if argv is None else argv)
    named = args_list[0] if args_list and args_list[0] in SUBCOMMANDS else None
    try:
        parser = build_parser(named)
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
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
        result.append(EXIT_CLOSED_PIPE)
    except KeyboardInterrupt:
        result.append(EXIT_INTERRUPTED)
    except ModuleNotFoundError as e:
        extra = EXTRA_OF.get((e.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"picc: this command needs the Python package {e.name!r}, which picc installs "
              f"with its {extra!r} extra: pip install 'picc[{extra}]' (or 'picc[full]')",
              file=sys.stderr)
        result.append(EXIT_USAGE)


# Third-party modules by the extra that installs them (pyproject.toml): a
# command run without its extra says what to install instead of a traceback.
EXTRA_OF = {
    "can": "can", "lark": "compiler", "jinja2": "compiler", "cantools": "compiler",
    "numpy": "sim", "scipy": "sim", "matplotlib": "sim", "numba": "sim",
    "tqdm": "sim", "dask": "campaign", "distributed": "campaign", "pyarrow": "campaign",
    "rtamt": "campaign", "tomli_w": "campaign", "libsumo": "sumo", "sumo": "sumo",
    "hypothesis": "dev",                    # picc.verify.gen: generated specs for tests
}


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit fails no more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):   # no file descriptor (stdout replaced in-process)
        pass


def _interrupt(worker: threading.Thread) -> None:
    """Raise KeyboardInterrupt in the worker and give it a moment to unwind."""
    ident = worker.ident
    if ident is not None:
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(ident),
                                                   ctypes.py_object(KeyboardInterrupt))
    worker.join(_UNWIND_S)


def main(argv: Sequence[str] | None = None) -> int:
    """Run picc; deep specs get a large stack, so the run happens on its own thread.

    The main thread only waits: Ctrl-C reaches it, which interrupts the worker
    and ends with EXIT_INTERRUPTED and one line on stderr.
    """
    sys.setrecursionlimit(100_000)
    threading.stack_size(512 * 1024 * 1024)
    result: list[int] = []
    done = threading.Event()
    worker = threading.Thread(target=_run, args=(argv, result, done), name="picc", daemon=True)
    interrupt.install()
    try:
        worker.start()
        while not done.wait(0.2):     # an Event, not join: see picc.cli.interrupt
            pass
    except KeyboardInterrupt:
        if not interrupt.stop_gracefully(done):    # picc run, picc hub stop by themselves
            try:
                _interrupt(worker)
            except KeyboardInterrupt:   # a second Ctrl-C: stop unwinding
                pass
            print("picc: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
    if result and result[0] == EXIT_INTERRUPTED:   # interrupted inside the worker
        print("picc: interrupted", file=sys.stderr)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_CLOSED_PIPE
    return result[0] if result else EXIT_INPUT


_LEFT_TO_EXIT: list[object] = []
_EXITING_FAST = [False]


def leave_to_exit(obj: object) -> None:
    """Let the process's end free ``obj`` (a command's large result, such as a
    checked spec's millions of AST nodes) instead of freeing it object by
    object: a command that calls this makes :func:`main_exit` end with
    ``os._exit`` once the output is flushed.  In-process callers of
    :func:`main` (tests) keep nothing."""
    if _EXITING_FAST[0]:
        _LEFT_TO_EXIT.append(obj)


def main_exit() -> None:
    """Console-script entry point.

    After a command that left its result to the exit (:func:`leave_to_exit`:
    ``picc check``) it ends with ``os._exit`` once stdout and stderr are
    flushed: the interpreter's shutdown (freeing every object, module by
    module, and a last garbage collection) took 13 of 29 s after checking
    100,000 definitions.  Every other command ends the ordinary way, so that
    libraries' exit handlers (Dask, libsumo) still run."""
    _EXITING_FAST[0] = True
    try:
        code = main()
    except KeyboardInterrupt:
        print("picc: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    if not _LEFT_TO_EXIT:
        sys.exit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:
            if stream is sys.stdout:
                _silence_stdout()
                code = EXIT_CLOSED_PIPE if code == EXIT_OK else code
        except (OSError, ValueError):
            pass
    os._exit(code)
