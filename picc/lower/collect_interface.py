"""Pass: the kind of every π name of the interface in force (command, query,
service, signal), sorted by name, and the declared types of their objects."""

from __future__ import annotations

from picc.check.model import PI_KINDS
from picc.lower.context import LowerContext


def run(ctx: LowerContext) -> None:
    for name in sorted(ctx.program.members):
        kind = ctx.program.members[name].kind
        if kind in PI_KINDS:
            ctx.interface[name] = kind
            params = tuple(ctx.program.members[name].params)
            if params and kind != "signal":
                ctx.types[name] = params
