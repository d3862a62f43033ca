"""Pass: the frame layout of each definition — its parameters first, then
every bound name (input binders, ``new`` names) in source order.  A binder
that shadows a name already in the frame gets a slot of its own (``x.1``), so
every binding occurrence has a distinct slot."""

from __future__ import annotations

from picc.lower.context import Frame, LowerContext
from picc.lower.walk import processes
from picc.syntax import ast


def run(ctx: LowerContext) -> None:
    for behavior, definition in ctx.definitions():
        frame = Frame()
        for p in definition.params:
            frame.bind(p)
        for proc in processes(definition.body):
            if isinstance(proc, ast.Seq) and isinstance(proc.prefix, ast.Input):
                for b in proc.prefix.binders:
                    frame.bind(b)
            elif isinstance(proc, ast.Restrict):
                for n in proc.names:
                    frame.bind(n)
        ctx.frames[(behavior, definition.name.text)] = frame
