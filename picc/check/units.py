"""Physical units of automaton parameters, observables and guard expressions.

A unit is a product of base units with integer exponents, written as in the
grammar: ``m``, ``s``, ``m/s``, ``m/s^2``, ``kg*m/s^2`` is not allowed (no
``*`` in the notation: write a compound as ``kg/s``...).  ``parse_unit`` turns
the text into a :class:`Dim`; :func:`run` checks every guard: ``+``, ``-`` and
the comparisons need both sides in one unit, ``*`` multiplies units and
``|e|`` and ``-e`` keep it.  A numeric literal takes the unit its context
needs (``|dist_x(L) - 10| < 0.5`` is read in metres).  A parameter declared
without a unit is dimensionless: used where a unit is needed it is an error
(E0223) that suggests the unit to declare.
"""

from __future__ import annotations

from dataclasses import dataclass

from picc.check.automata import declared_automata
from picc.check.model import Program
from picc.diagnostics import Diagnostics, Note
from picc.syntax import ast

BASE_UNITS = ("m", "s", "kg", "rad")


@dataclass(frozen=True, slots=True)
class Dim:
    """A unit as base-unit exponents, sorted by base (dimensionless: empty)."""

    powers: tuple[tuple[str, int], ...] = ()

    def __mul__(self, other: Dim) -> Dim:
        acc = dict(self.powers)
        for base, n in other.powers:
            acc[base] = acc.get(base, 0) + n
        return Dim(tuple(sorted((b, n) for b, n in acc.items() if n != 0)))

    @property
    def dimensionless(self) -> bool:
        return not self.powers

    def __str__(self) -> str:
        if not self.powers:
            return "1 (no unit)"
        num = [b if n == 1 else f"{b}^{n}" for b, n in self.powers if n > 0]
        den = [b if n == -1 else f"{b}^{-n}" for b, n in self.powers if n < 0]
        text = "*".join(num) or "1"
        return text + "".join(f"/{d}" for d in den)


NONE = Dim()


def parse_unit(text: str) -> Dim | None:
    """``m/s^2`` -> Dim; None when a part is not one of :data:`BASE_UNITS`."""
    dim = NONE
    for i, part in enumerate(text.split("/")):
        base, _, exp = part.partition("^")
        if base not in BASE_UNITS:
            return None
        n = int(exp) if exp else 1
        dim = dim * Dim(((base, n if i == 0 else -n),))
    return dim


# ------------------------------------------------------------- the check

@dataclass(frozen=True, slots=True)
class _Q:
    """The unit inferred for an expression; ``literal`` when it can take any unit,
    ``bare`` names a parameter declared without a unit (dimensionless)."""

    dim: Dim
    literal: bool = False
    bare: ast.Param | None = None
    unknown: bool = False


_ANY = _Q(NONE, literal=True)
_UNKNOWN = _Q(NONE, unknown=True)


class _Units:
    def __init__(self, prog: Program, automaton: ast.Automaton, diags: Diagnostics) -> None:
        self.prog = prog
        self.diags = diags
        self.params: dict[str, ast.Param] = {}
        for p in automaton.params:
            self.params.setdefault(p.name.text, p)

    def param_dim(self, p: ast.Param) -> Dim | None:
        return NONE if p.unit is None else parse_unit(p.unit)

    def expr(self, e: ast.Expr) -> _Q:
        if isinstance(e, ast.Number):
            return _ANY
        if isinstance(e, ast.Name):
            p = self.params.get(e.ident.text)
            if p is None:
                obs = self.prog.observables.get(e.ident.text)
                dim = parse_unit(obs.unit) if obs is not None else None
                return _UNKNOWN if dim is None else _Q(dim)   # else E0218 (automata)
            dim = self.param_dim(p)
            if dim is None:
                return _UNKNOWN          # E0224
            return _Q(dim, bare=p if p.unit is None else None)
        if isinstance(e, ast.ObsCall):
            obs = self.prog.observables.get(e.name.text)
            if obs is None:
                return _UNKNOWN
            dim = parse_unit(obs.unit)
            return _UNKNOWN if dim is None else _Q(dim)
        if isinstance(e, (ast.Abs, ast.Neg)):
            return self.expr(e.operand)
        assert isinstance(e, ast.BinOp)
        left, right = self.expr(e.left), self.expr(e.right)
        if e.op == "*":
            if left.unknown or right.unknown:
                return _UNKNOWN
            if left.literal and right.literal:
                return _ANY
            if left.literal:
                return right
            if right.literal:
                return left
            return _Q(left.dim * right.dim)
        return self.same(left, right, e.left, e.right, f"`{e.op}`")

    def same(self, left: _Q, right: _Q, le: ast.Expr, re: ast.Expr, what: str) -> _Q:
        """Both sides in one unit; report when they are not."""
        if left.unknown or right.unknown:
            return _UNKNOWN
        if left.literal:
            return right
        if right.literal:
            return left
        if left.dim == right.dim:
            return left
        for q, e, other in ((left, le, right), (right, re, left)):
            if q.bare is not None and q.dim.dimensionless:
                self.diags.error(
                    "E0223",
                    f"parameter `{q.bare.name.text}` has no unit, but {what} needs it "
                    f"in {other.dim}",
                    e.span,
                    Note(f"declare its unit: `param {q.bare.name.text}: {other.dim} = "
                         f"{q.bare.default.text}`", q.bare.span))
                return _UNKNOWN
        self.diags.error("E0222", f"{what} needs both sides in one unit; the left is in "
                         f"{left.dim}, the right in {right.dim}", le.span.to(re.span))
        return _UNKNOWN

    def guard(self, g: ast.Guard) -> None:
        if isinstance(g, ast.Compare):
            self.same(self.expr(g.left), self.expr(g.right), g.left, g.right,
                      f"the comparison `{g.op}`")
        elif isinstance(g, ast.BoolOp):
            for o in g.operands:
                self.guard(o)
        else:
            self.guard(g.operand)


def run(prog: Program, diags: Diagnostics) -> None:
    """E0222, E0223, E0224: units of parameters, observables and guards."""
    for iface in prog.spec.interfaces:
        for m in iface.members:
            if m.kind == "observable" and parse_unit(m.unit) is None:
                diags.error("E0224", f"unknown unit `{m.unit}`; units are built from "
                            f"{', '.join(BASE_UNITS)} with `/` and `^n`", m.span)
    for a in declared_automata(prog):
        for p in a.params:
            if p.unit is not None and parse_unit(p.unit) is None:
                diags.error("E0224", f"unknown unit `{p.unit}`; units are built from "
                            f"{', '.join(BASE_UNITS)} with `/` and `^n` (m, s, m/s, m/s^2)",
                            p.span)
        checker = _Units(prog, a, diags)
        for mode in a.modes:
            for t in mode.transitions:
                if t.guard is not None:
                    checker.guard(t.guard)
