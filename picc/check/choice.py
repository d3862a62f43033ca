"""E0112: a choice branch that does not start with an input, ``tau`` or a match.

Checked after unfolding calls (``Go + c(x) . P`` where ``Go = 'drive . Go``
starts with an output).  A branch that is itself a choice is checked as one.
"""

from __future__ import annotations

from picc.check.heads import DESCRIBE, heads
from picc.check.model import Program
from picc.check.walk import analyse
from picc.diagnostics import Diagnostics
from picc.syntax import ast

_OK = frozenset({"input", "tau", "match"})


def run(program: Program, diags: Diagnostics) -> None:
    h = heads(program)
    for info in analyse(program).defs:
        for choice in info.choices:
            for branch in choice.branches:
                start = branch
                while isinstance(start, ast.Restrict):
                    start = start.body
                if isinstance(start, ast.Choice):
                    continue
                bad = sorted(h.kinds_of(info.behavior, start) - _OK)
                if not bad:
                    continue
                what = " or ".join(DESCRIBE[k] for k in bad)
                if isinstance(start, ast.Call):
                    how, span = f"`{start.name.text}` starts with {what}", start.name.span
                elif isinstance(start, ast.Seq):
                    how, span = f"this branch starts with {what}", start.prefix.span
                else:
                    how, span = f"this branch is {what}", start.span
                diags.error("E0112", f"{how}; each branch of a choice must start with an "
                            "input, `tau` or a match", span)
