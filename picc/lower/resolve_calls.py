"""Pass: resolve every process call ``A(u, v)`` to ``(behavior, definition)``
with :meth:`Program.resolve` — a local definition first, else another
behavior's entry point (a change of role) — and check its arity."""

from __future__ import annotations

from picc.lower.context import LowerContext, LoweringFailed, key
from picc.lower.walk import processes
from picc.syntax import ast


def run(ctx: LowerContext) -> None:
    failed = False
    for behavior, definition in ctx.definitions():
        for proc in processes(definition.body):
            if not isinstance(proc, ast.Call):
                continue
            target = ctx.program.resolve(behavior, proc.name.text)
            if target is None:
                ctx.error("E0401", f"`{proc.name.text}` is neither a definition of behavior "
                          f"{behavior} nor a behavior", proc.name.span)
                failed = True
                continue
            tb, tdef = target
            if len(tdef.params) != len(proc.args):
                ctx.error("E0402", f"`{proc.name.text}` takes {len(tdef.params)} argument"
                          f"{'' if len(tdef.params) == 1 else 's'}, given {len(proc.args)}",
                          proc.span)
                failed = True
                continue
            ctx.calls[key(proc.span)] = (tb, tdef.name.text)
    if failed:
        raise LoweringFailed
