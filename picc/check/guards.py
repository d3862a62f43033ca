"""Guards as text and as intervals: what the automaton checks reason with.

:func:`expr_text` / :func:`guard_text` print a guard the way it is written
(for messages and graphs).  :func:`dnf` reads a guard as a disjunction of
conjunctions of interval constraints on *atoms* (an observable such as
``dist_x(L)``, or ``|dist_x(L) - d_x|``); a comparison picc cannot read that
way (two non-constant sides, a product of observables) constrains nothing.
Parameters are read at their default values: what the checks conclude holds
for those values, and the messages say so.

- ``|G| < c`` (or ``<=``) with ``G = a*K + b`` linear in one atom ``K`` also
  bounds ``K`` to ``((-c - b)/a, (c - b)/a)``; every ``|G|`` is at least 0.
- A conjunction is empty when some atom's intervals do not meet: that guard
  can never hold (``|e| < 0``, ``1 < 0``, ``x < 0 and x > 1``).
- Two guards are exclusive when every pair of their conjunctions is empty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from picc.syntax import ast

# ------------------------------------------------------------------ printing

_PREC = {"+": 1, "-": 1, "*": 2}


def _num(n: ast.Number) -> str:
    return n.text


def expr_text(e: ast.Expr, prec: int = 0) -> str:
    """The expression in the notation, with only the parentheses it needs."""
    if isinstance(e, ast.Number):
        return _num(e)
    if isinstance(e, ast.Name):
        return e.ident.text
    if isinstance(e, ast.ObsCall):
        return f"{e.name.text}({', '.join(a.text for a in e.args)})" if e.args else e.name.text
    if isinstance(e, ast.Abs):
        return f"|{expr_text(e.operand)}|"
    if isinstance(e, ast.Neg):
        return f"-{expr_text(e.operand, 3)}"
    p = _PREC[e.op]
    text = f"{expr_text(e.left, p)} {e.op} {expr_text(e.right, p + 1)}"
    return f"({text})" if p < prec else text


def guard_text(g: ast.Guard, prec: int = 0) -> str:
    """The guard in the notation; ``and`` binds tighter than ``or``."""
    if isinstance(g, ast.Compare):
        return f"{expr_text(g.left)} {g.op} {expr_text(g.right)}"
    if isinstance(g, ast.Not):
        inner = guard_text(g.operand, 3)      # a BoolOp comes back in parentheses
        return f"not ({inner})" if isinstance(g.operand, ast.Compare) else f"not {inner}"
    p = 1 if g.op == "or" else 2
    text = f" {g.op} ".join(guard_text(o, p + 1) for o in g.operands)
    return f"({text})" if p < prec else text


# ----------------------------------------------------------------- intervals

@dataclass(frozen=True, slots=True)
class Interval:
    """A set of reals ``lo .. hi``; each end open or closed."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_closed: bool = False
    hi_closed: bool = False

    def meet(self, other: Interval) -> Interval:
        if other.lo > self.lo or (other.lo == self.lo and not other.lo_closed):
            lo, lo_c = other.lo, other.lo_closed
        else:
            lo, lo_c = self.lo, self.lo_closed
        if other.hi < self.hi or (other.hi == self.hi and not other.hi_closed):
            hi, hi_c = other.hi, other.hi_closed
        else:
            hi, hi_c = self.hi, self.hi_closed
        return Interval(lo, hi, lo_c, hi_c)

    @property
    def empty(self) -> bool:
        return self.lo > self.hi or (self.lo == self.hi and not (self.lo_closed and self.hi_closed))


ALL = Interval()
NONNEG = Interval(0.0, math.inf, True, False)
Conj = dict[str, Interval]          # atom text -> interval; an empty dict is "true"
FALSE: list[Conj] = []              # a DNF with no conjunction holds never
MAX_CONJS = 64                      # beyond this, a guard is read as "may hold"


def _flip(op: str) -> str:
    return {"<": ">", ">": "<", "<=": ">=", ">=": "<=", "==": "=="}[op]


def _negate(op: str) -> str | None:
    return {"<": ">=", ">": "<=", "<=": ">", ">=": "<"}.get(op)


def _bound(op: str, c: float) -> list[Interval]:
    """The set of x with ``x op c``."""
    if op == "<":
        return [Interval(hi=c)]
    if op == "<=":
        return [Interval(hi=c, hi_closed=True)]
    if op == ">":
        return [Interval(lo=c)]
    if op == ">=":
        return [Interval(lo=c, lo_closed=True)]
    return [Interval(c, c, True, True)]


@dataclass(frozen=True, slots=True)
class _Lin:
    """``a * atom + b`` (``atom`` None: the constant b); None from _lin: not linear."""

    a: float
    atom: ast.Expr | None
    b: float


class GuardReader:
    """Reads guards of one automaton, parameters at their defaults."""

    def __init__(self, params: dict[str, float]) -> None:
        self.params = params
        self._cache: dict[tuple[int, bool], tuple[ast.Guard, list[Conj] | None]] = {}

    def lin(self, e: ast.Expr) -> _Lin | None:
        if isinstance(e, ast.Number):
            return _Lin(0.0, None, e.value)
        if isinstance(e, ast.Name) and e.ident.text in self.params:
            return _Lin(0.0, None, self.params[e.ident.text])
        if isinstance(e, (ast.Name, ast.ObsCall)):
            return _Lin(1.0, e, 0.0)
        if isinstance(e, ast.Abs):
            inner = self.lin(e.operand)
            if inner is not None and inner.atom is None:
                return _Lin(0.0, None, abs(inner.b))
            return _Lin(1.0, e, 0.0)
        if isinstance(e, ast.Neg):
            inner = self.lin(e.operand)
            return None if inner is None else _Lin(-inner.a, inner.atom, -inner.b)
        left, right = self.lin(e.left), self.lin(e.right)
        if left is None or right is None:
            return None
        if e.op == "*":
            if left.atom is None:
                return _Lin(left.b * right.a, right.atom, left.b * right.b)
            if right.atom is None:
                return _Lin(right.b * left.a, left.atom, right.b * left.b)
            return _Lin(1.0, e, 0.0)       # a product of atoms is an atom
        sign = 1.0 if e.op == "+" else -1.0
        if left.atom is None or right.atom is None or expr_text(left.atom) == expr_text(right.atom):
            atom = left.atom if left.atom is not None else right.atom
            return _Lin(left.a + sign * right.a, atom, left.b + sign * right.b)
        return None                         # two different atoms: not read

    def compare(self, op: str, left: ast.Expr, right: ast.Expr) -> list[Conj] | None:
        """The comparison as a DNF, or None when it cannot be read."""
        lhs, rhs = self.lin(left), self.lin(right)
        if lhs is None or rhs is None:
            return None
        if lhs.atom is not None and rhs.atom is not None and expr_text(lhs.atom) != expr_text(rhs.atom):
            return None
        atom = lhs.atom if lhs.atom is not None else rhs.atom
        a = lhs.a - rhs.a                   # a*atom + b  op  0
        b = lhs.b - rhs.b
        if atom is None or a == 0.0:
            holds = {"<": b < 0, "<=": b <= 0, ">": b > 0, ">=": b >= 0, "==": b == 0}[op]
            return [{}] if holds else FALSE
        if a < 0:
            op, a, b = _flip(op), -a, -b
        c = -b / a                          # atom op c
        key = expr_text(atom)
        out: list[Conj] = []
        for iv in _bound(op, c):
            conj: Conj = {key: iv.meet(NONNEG) if isinstance(atom, ast.Abs) else iv}
            if isinstance(atom, ast.Abs) and op in ("<", "<=", "=="):
                inner = self.lin(atom.operand)
                if inner is not None and inner.atom is not None and inner.a != 0.0:
                    closed = op != "<"
                    lo, hi = (-c - inner.b) / inner.a, (c - inner.b) / inner.a
                    lo, hi = min(lo, hi), max(lo, hi)
                    conj[expr_text(inner.atom)] = Interval(lo, hi, closed, closed)
            out.append(conj)
        return out

    def dnf(self, g: ast.Guard, negate: bool = False) -> list[Conj] | None:
        """The guard (or its negation) as a list of conjunctions; None: unknown."""
        key = (id(g), negate)
        hit = self._cache.get(key)
        if hit is not None and hit[0] is g:
            return hit[1]
        out = self._dnf(g, negate)
        self._cache[key] = (g, out)
        return out

    def _dnf(self, g: ast.Guard, negate: bool) -> list[Conj] | None:
        if isinstance(g, ast.Not):
            return self.dnf(g.operand, not negate)
        if isinstance(g, ast.Compare):
            if negate:
                op = _negate(g.op)
                if op is None:              # not (a == b): a union, read as unknown
                    return None
                return self.compare(op, g.left, g.right)
            return self.compare(g.op, g.left, g.right)
        parts = [self.dnf(o, negate) for o in g.operands]
        conjunctive = (g.op == "and") != negate
        if conjunctive:
            acc: list[Conj] = [{}]
            for p in parts:
                if p is None:
                    continue                # an unknown operand constrains nothing
                acc = [_merge(x, y) for x in acc for y in p]
                acc = [c for c in acc if not _empty(c)]
                if len(acc) > MAX_CONJS:
                    return None
            return acc
        if any(p is None for p in parts):
            return None
        out = [c for p in parts if p is not None for c in p]
        return None if len(out) > MAX_CONJS else out

    def never(self, g: ast.Guard) -> bool:
        """True when the guard can be shown never to hold."""
        d = self.dnf(g)
        return d is not None and not [c for c in d if not _empty(c)]

    def always(self, g: ast.Guard) -> bool:
        """True when the guard can be shown always to hold (its negation never does)."""
        d = self.dnf(g, negate=True)
        return d is not None and not [c for c in d if not _empty(c)]

    def exclusive(self, g: ast.Guard, h: ast.Guard) -> bool:
        """True when the two guards can be shown never to hold together."""
        dg, dh = self.dnf(g), self.dnf(h)
        if dg is None or dh is None:
            return False
        return all(_empty(_merge(x, y)) for x in dg for y in dh)


def _merge(x: Conj, y: Conj) -> Conj:
    out = dict(x)
    for k, iv in y.items():
        out[k] = out[k].meet(iv) if k in out else iv
    return out


def _empty(c: Conj) -> bool:
    return any(iv.empty for iv in c.values())
