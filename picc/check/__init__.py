"""Static checks over a :class:`~picc.check.model.Program`.

Each check is a module with ``run(program, diags)``; :data:`PASSES` lists them
in the order they run.  A check reports every problem it finds and never
stops the others: one bad definition does not hide the next.
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType

from picc.check.model import Program
from picc.diagnostics import Diagnostics

CheckFn = Callable[[Program, Diagnostics], None]

PASSES: tuple[str, ...] = (
    # filled in as checks land; each name is a module of this package
    # processes (issue 2): blocks, binders, names, calls, interface use, guards
    "behaviors", "binders", "free_names", "calls", "interface_use",
    "replication", "recursion", "choice", "unused", "reachability",
    # time (issue 11): after(t) takes a positive finite number of seconds
    "timeouts",
    # automata, interfaces and roles (issue 3), after the process checks:
    "interfaces", "automata", "units", "roles",
)


def _load(name: str) -> ModuleType:
    import importlib

    return importlib.import_module(f"picc.check.{name}")


def run_checks(program: Program, diags: Diagnostics) -> None:
    """Run every check of :data:`PASSES` in order."""
    for name in PASSES:
        fn: CheckFn = _load(name).run
        fn(program, diags)
