"""Lowering: a checked :class:`~picc.check.model.Program` to the state tables of
:mod:`picc.runtime.ir` (the contract with the runtime and the verifier).

Each pass is a module of this package with ``run(ctx)``; :data:`PASSES` lists
them in the order they run.  A pass reads what earlier passes left in the
:class:`~picc.lower.context.LowerContext` and adds its own part; problems are
reported as ``E04xx`` diagnostics and never raised.  ``docs/lowering.md``
describes the tables the passes build.
"""

from __future__ import annotations

import importlib

from picc.check.model import Program
from picc.diagnostics import Diagnostics
from picc.lower.context import LowerContext, LoweringFailed
from picc.runtime.ir import ProgramTable

PASSES: tuple[str, ...] = (
    "collect_interface",   # free-name kinds: command, query, service, signal
    "resolve_calls",       # every A(u, v) to (behavior, definition)
    "assign_slots",        # frame layout of each definition: params, then binders
    "lower_processes",     # definitions to states, a state per continuation point
    "lower_automata",      # automata to mode tables with guard functions
    "assemble",            # the ProgramTable, with the spec's hash
)


def lower(program: Program, diags: Diagnostics, *, spec_text: str | None = None) -> ProgramTable | None:
    """Run every pass of :data:`PASSES`; None when one of them reported an error.

    ``spec_text`` is the text the spec's hash is taken of (read from
    ``program.path`` when not given).
    """
    ctx = LowerContext(program=program, diags=diags, spec_text=spec_text)
    for name in PASSES:
        module = importlib.import_module(f"picc.lower.{name}")
        try:
            module.run(ctx)
        except LoweringFailed:
            return None
    return ctx.table


__all__ = ["PASSES", "lower"]
