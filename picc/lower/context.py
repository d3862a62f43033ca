"""What the lowering passes share: the program, the diagnostics, and the
partial results each pass leaves for the next."""

from __future__ import annotations

from dataclasses import dataclass, field

from picc.check.model import Program
from picc.diagnostics import Diagnostics, Span
from picc.runtime.ir import AutomatonTable, BehaviorTable, ProgramTable
from picc.syntax import ast

SpanKey = tuple[str, int, int, int, int]


def key(span: Span) -> SpanKey:
    """A hashable key for a node of the AST, by where it is."""
    return (span.path, span.line, span.column, span.end_line, span.end_column)


class LoweringFailed(Exception):
    """Raised by a pass after it reported errors, to stop the later passes."""


@dataclass
class Frame:
    """A definition's frame layout: slot names (params first) and, for every
    binding occurrence (parameter, input binder, ``new`` name), its slot."""

    slots: list[str] = field(default_factory=list)
    binders: dict[SpanKey, int] = field(default_factory=dict)

    def bind(self, ident: ast.Ident) -> int:
        """A new slot for this binding occurrence; a name bound again gets ``x.1``, ``x.2``..."""
        name = ident.text
        taken = set(self.slots)
        n = 0
        while name in taken:
            n += 1
            name = f"{ident.text}.{n}"
        self.slots.append(name)
        self.binders[key(ident.span)] = len(self.slots) - 1
        return len(self.slots) - 1


@dataclass
class LowerContext:
    """The state of one lowering run."""

    program: Program
    diags: Diagnostics
    spec_text: str | None = None
    interface: dict[str, str] = field(default_factory=dict)                 # name -> kind
    types: dict[str, tuple[str, ...]] = field(default_factory=dict)         # name -> object types
    calls: dict[SpanKey, tuple[str, str]] = field(default_factory=dict)     # call span -> target
    frames: dict[tuple[str, str], Frame] = field(default_factory=dict)      # (behavior, def)
    behaviors: dict[str, BehaviorTable] = field(default_factory=dict)
    automata: dict[str, AutomatonTable] = field(default_factory=dict)
    table: ProgramTable | None = None

    def error(self, code: str, message: str, span: Span) -> None:
        self.diags.error(code, message, span)

    def definitions(self) -> list[tuple[str, ast.Definition]]:
        """Every (behavior, definition) in source order, first of each name."""
        return [(b, d) for b, defs in self.program.definitions.items() for d in defs.values()]
