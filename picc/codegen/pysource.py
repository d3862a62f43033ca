"""Python source for the values of a state table: operations, tuples,
literals and guard expressions.  Everything a spec names appears as a string
literal (``repr``), never as Python code."""

from __future__ import annotations

import dataclasses

from picc.codegen.names import literal
from picc.lower.guards import (
    Binary,
    Cmp,
    GBool,
    GExpr,
    Logic,
    Negation,
    Num,
    Observe,
    ParamRef,
    Unary,
)
from picc.runtime.ir import Lit


def value(v: object) -> str:
    """Source for an IR value: ints, strs, bools, None, Lit, tuples and op dataclasses."""
    if isinstance(v, Lit):
        return f"Lit({literal(v.value)})"
    if isinstance(v, tuple):
        if len(v) == 1:
            return f"({value(v[0])},)"
        return f"({', '.join(value(x) for x in v)})"
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        args = ", ".join(f"{f.name}={value(getattr(v, f.name))}" for f in dataclasses.fields(v))
        return f"{type(v).__name__}({args})"
    return literal(v)


def classes(v: object) -> set[str]:
    """The IR class names the source of ``v`` mentions (for the import line)."""
    if isinstance(v, Lit):
        return {"Lit"}
    if isinstance(v, tuple):
        return set().union(*(classes(x) for x in v)) if v else set()
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        out = {type(v).__name__}
        for f in dataclasses.fields(v):
            out |= classes(getattr(v, f.name))
        return out
    return set()


# -------------------------------------------------------------- guards
_PREC = {"or": 1, "and": 2, "not": 3, "cmp": 4, "+": 5, "-": 5, "*": 6, "neg": 7, "atom": 9}


def _expr(e: GExpr, outer: int) -> str:
    if isinstance(e, Num):
        text = literal(e.value)
        return f"({text})" if text.startswith("-") and outer > _PREC["+"] else text
    if isinstance(e, ParamRef):
        return f"p[{literal(e.name)}]"
    if isinstance(e, Observe):
        args = "".join(f", v[{literal(a)}]" for a in e.args)
        return f"obs.observe({literal(e.name)}{args})"
    if isinstance(e, Unary):
        if e.op == "abs":
            return f"abs({_expr(e.operand, 0)})"
        text = f"-{_expr(e.operand, _PREC['neg'])}"
        return f"({text})" if outer > _PREC["neg"] else text
    prec = _PREC[e.op]
    text = f"{_expr(e.left, prec)} {e.op} {_expr(e.right, prec + 1)}"
    return f"({text})" if outer > prec else text


def guard(g: GBool, outer: int = 0) -> str:
    """A Python expression over ``obs``, ``p`` (parameters) and ``v`` (leader variables)."""
    if isinstance(g, Cmp):
        text = f"{_expr(g.left, _PREC['cmp'] + 1)} {g.op} {_expr(g.right, _PREC['cmp'] + 1)}"
        prec = _PREC["cmp"]
    elif isinstance(g, Negation):
        text = f"not {guard(g.operand, _PREC['not'])}"
        prec = _PREC["not"]
    else:
        assert isinstance(g, Logic)
        prec = _PREC[g.op]
        text = f" {g.op} ".join(guard(o, prec + 1) for o in g.operands)
    return f"({text})" if outer > prec else text


def guard_uses(g: GBool) -> tuple[bool, bool, bool]:
    """Whether the guard reads (observations, parameters, leader variables)."""
    uses = [False, False, False]

    def ex(e: GExpr) -> None:
        if isinstance(e, ParamRef):
            uses[1] = True
        elif isinstance(e, Observe):
            uses[0] = True
            uses[2] = uses[2] or bool(e.args)
        elif isinstance(e, Unary):
            ex(e.operand)
        elif isinstance(e, Binary):
            ex(e.left)
            ex(e.right)

    def gb(x: GBool) -> None:
        if isinstance(x, Cmp):
            ex(x.left)
            ex(x.right)
        elif isinstance(x, Negation):
            gb(x.operand)
        else:
            for o in x.operands:
                gb(o)

    gb(g)
    return uses[0], uses[1], uses[2]
