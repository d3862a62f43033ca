"""Pass: the :class:`ProgramTable` — behaviors and automata in source order,
roles (behavior -> automaton), the interface kinds, and the spec's hash
(the first 16 hex digits of the SHA-256 of its text; of its AST's ``repr``
when the text was not given and the file cannot be read)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from picc.lower.context import LowerContext, LoweringFailed
from picc.runtime.ir import ProgramTable


def spec_hash(text: str) -> str:
    """The hash generated files name their spec by."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def run(ctx: LowerContext) -> None:
    text = ctx.spec_text
    if text is None:
        try:
            text = Path(ctx.program.path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            text = repr(ctx.program.spec)     # a spec parsed from memory: hash its AST
    failed = False
    for name, b in ctx.program.behaviors.items():
        if name not in ctx.behaviors or name not in ctx.behaviors[name].definitions:
            ctx.error("E0410", f"behavior {name} has no definition named {name}, its entry point",
                      b.name.span)
            failed = True
    roles: dict[str, str] = {}
    for name, role in ctx.program.roles.items():
        if role.automaton.text not in ctx.automata:
            ctx.error("E0416", f"role {name} names no automaton `{role.automaton.text}`",
                      role.automaton.span)
            failed = True
            continue
        roles[name] = role.automaton.text
    if failed:
        raise LoweringFailed
    ctx.table = ProgramTable(
        behaviors=dict(ctx.behaviors),
        automata=dict(ctx.automata),
        roles=roles,
        interface=dict(ctx.interface),
        types=dict(ctx.types),
        spec_path=ctx.program.path,
        spec_hash=spec_hash(text),
    )
