"""Guards of automaton transitions: a small expression tree with names
resolved (a parameter, an observable, a leader variable), evaluated in
memory by :class:`CompiledGuard` and printed as Python by ``picc.codegen``.

Both read the same tree, so a table lowered in memory and the generated
module decide every guard alike.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from picc.runtime.ir import Observations


@dataclass(frozen=True, slots=True)
class Num:
    """A number."""

    value: float


@dataclass(frozen=True, slots=True)
class ParamRef:
    """An automaton parameter, read from the parameter map."""

    name: str


@dataclass(frozen=True, slots=True)
class Observe:
    """An observable applied to leader variables, ``dist_x(L)``."""

    name: str
    args: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class Unary:
    """``abs`` or ``neg``."""

    op: str
    operand: GExpr


@dataclass(frozen=True, slots=True)
class Binary:
    """``+``, ``-``, ``*``."""

    op: str
    left: GExpr
    right: GExpr


GExpr = Num | ParamRef | Observe | Unary | Binary


@dataclass(frozen=True, slots=True)
class Cmp:
    """``a < b`` (``<``, ``<=``, ``>``, ``>=``, ``==``)."""

    op: str
    left: GExpr
    right: GExpr


@dataclass(frozen=True, slots=True)
class Logic:
    """``and`` / ``or`` of two or more guards."""

    op: str
    operands: tuple[GBool, ...]


@dataclass(frozen=True, slots=True)
class Negation:
    """``not g``."""

    operand: GBool


GBool = Cmp | Logic | Negation

COMPARE: dict[str, Callable[[float, float], bool]] = {
    "<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq,
}
ARITH: dict[str, Callable[[float, float], float]] = {
    "+": operator.add, "-": operator.sub, "*": operator.mul,
}


def evaluate(e: GExpr, obs: Observations, p: Mapping[str, float], v: Mapping[str, object]) -> float:
    if isinstance(e, Num):
        return e.value
    if isinstance(e, ParamRef):
        return p[e.name]
    if isinstance(e, Observe):
        return obs.observe(e.name, *(v[a] for a in e.args))
    if isinstance(e, Unary):
        x = evaluate(e.operand, obs, p, v)
        return abs(x) if e.op == "abs" else -x
    return ARITH[e.op](evaluate(e.left, obs, p, v), evaluate(e.right, obs, p, v))


def decide(g: GBool, obs: Observations, p: Mapping[str, float], v: Mapping[str, object]) -> bool:
    if isinstance(g, Cmp):
        return COMPARE[g.op](evaluate(g.left, obs, p, v), evaluate(g.right, obs, p, v))
    if isinstance(g, Negation):
        return not decide(g.operand, obs, p, v)
    if g.op == "and":
        return all(decide(o, obs, p, v) for o in g.operands)
    return any(decide(o, obs, p, v) for o in g.operands)


@dataclass(frozen=True, slots=True)
class CompiledGuard:
    """A guard as the runtime calls it, ``guard(obs, params, leader_vars)``,
    keeping its tree for the code generator."""

    tree: GBool

    def __call__(self, obs: Observations, p: Mapping[str, float], v: Mapping[str, object]) -> bool:
        return decide(self.tree, obs, p, v)
