"""Comparing ASTs without their spans."""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any

from picc.diagnostics import Diagnostics, Span
from picc.syntax import ast
from picc.syntax.parser import parse


def strip(node: Any) -> Any:
    """A span-free, path-free nested tuple of an AST: equal trees give equal tuples."""
    if isinstance(node, Span):
        return None
    if is_dataclass(node) and not isinstance(node, type):
        return (type(node).__name__,
                *(strip(getattr(node, f.name)) for f in fields(node) if f.name not in ("span", "path")))
    if isinstance(node, (tuple, list)):
        return tuple(strip(x) for x in node)
    return node


def parse_ok(text: str, path: str = "<test>") -> ast.Spec:
    """Parse text that must have no syntax error."""
    diags = Diagnostics()
    spec = parse(text, path, diags)
    assert not diags.has_errors, [f"{d.code} {d.span.line}:{d.span.column} {d.message}" for d in diags]
    return spec
