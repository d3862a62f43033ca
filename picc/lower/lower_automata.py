"""Pass: every automaton to an :class:`AutomatonTable` — parameters with
default and unit, leader variables, the initial mode and its resets, and per
mode the law on each axis (``x'`` longitudinal, ``y'`` lateral) and the
transitions in firing order.

Firing order: by ``priority`` (lower first; a transition without one has
priority 0), then source order.  Guard names resolve to the automaton's
parameters or to observables of the interface; observable arguments are
leader variables.
"""

from __future__ import annotations

from picc.diagnostics import Span
from picc.lower.context import LowerContext, LoweringFailed
from picc.lower.guards import (
    Binary,
    Cmp,
    CompiledGuard,
    GBool,
    GExpr,
    Logic,
    Negation,
    Num,
    Observe,
    ParamRef,
    Unary,
)
from picc.runtime.ir import AutomatonTable, LawRef, ModeTable, ParamInfo, TransitionTable
from picc.syntax import ast

AXES = {"x": "longitudinal", "y": "lateral"}


class _Automata:
    def __init__(self, ctx: LowerContext) -> None:
        self.ctx = ctx
        self.failed = False

    def error(self, code: str, message: str, span: Span) -> None:
        self.ctx.error(code, message, span)
        self.failed = True

    def expr(self, e: ast.Expr, auto: ast.Automaton) -> GExpr:
        params = {p.name.text for p in auto.params}
        variables = {v.text for v in auto.variables}
        # explicit stack-free recursion is not needed: guard depth is bounded by the parser
        if isinstance(e, ast.Number):
            return Num(float(e.value))
        if isinstance(e, ast.Name):
            name = e.ident.text
            if name in params:
                return ParamRef(name)
            if name in self.ctx.program.observables:
                return Observe(name, ())
            self.error("E0411", f"`{name}` in a guard is neither a parameter of {auto.name.text} "
                       "nor an observable", e.span)
            return Num(0.0)
        if isinstance(e, ast.ObsCall):
            name = e.name.text
            if name not in self.ctx.program.observables:
                self.error("E0411", f"`{name}` is not an observable of the interface in force",
                           e.name.span)
            for a in e.args:
                if a.text not in variables:
                    self.error("E0412", f"`{a.text}` is not a leader variable of "
                               f"{auto.name.text}", a.span)
            return Observe(name, tuple(a.text for a in e.args))
        if isinstance(e, ast.Abs):
            return Unary("abs", self.expr(e.operand, auto))
        if isinstance(e, ast.Neg):
            return Unary("neg", self.expr(e.operand, auto))
        return Binary(e.op, self.expr(e.left, auto), self.expr(e.right, auto))

    def guard(self, g: ast.Guard, auto: ast.Automaton) -> GBool:
        if isinstance(g, ast.Compare):
            return Cmp(g.op, self.expr(g.left, auto), self.expr(g.right, auto))
        if isinstance(g, ast.Not):
            return Negation(self.guard(g.operand, auto))
        return Logic(g.op, tuple(self.guard(o, auto) for o in g.operands))

    def mode(self, m: ast.Mode, auto: ast.Automaton) -> ModeTable:
        laws: dict[str, LawRef] = {}
        for f in m.flows:
            axis = AXES.get(f.variable.text)
            if axis is None:
                self.error("E0413", f"flow variable `{f.variable.text}'` is neither x' "
                           "(longitudinal) nor y' (lateral)", f.variable.span)
                continue
            laws.setdefault(axis, LawRef(f.law.text, tuple(a.text for a in f.args)))
        for axis, var in (("longitudinal", "x"), ("lateral", "y")):
            if axis not in laws:
                self.error("E0414", f"mode {m.name.text} gives no law for {var}' ({axis})",
                           m.name.span)
                laws[axis] = LawRef("", ())
        order = sorted(range(len(m.transitions)),
                       key=lambda i: (m.transitions[i].priority or 0, i))
        transitions = []
        for i in order:
            t = m.transitions[i]
            guard = CompiledGuard(self.guard(t.guard, auto)) if t.guard is not None else None
            transitions.append(TransitionTable(
                line=t.span.line,
                signal=t.signal.text if t.signal else None,
                guard=guard,
                guard_text=show_guard(t.guard) if t.guard is not None else "",
                resets=tuple((r.target.text, r.source.text) for r in t.resets),
                emits=tuple(e.signal.text for e in t.emits),
                target=t.target.text,
                become=t.become,
                priority=t.priority or 0,
            ))
        return ModeTable(m.name.text, m.span.line, laws["longitudinal"], laws["lateral"],
                         tuple(transitions))

    def automaton(self, a: ast.Automaton) -> AutomatonTable:
        params = {p.name.text: ParamInfo(float(p.default.value), str(p.unit or ""))
                  for p in a.params}
        modes = {m.name.text: self.mode(m, a) for m in a.modes}
        resets: tuple[tuple[str, str], ...] = ()
        if a.initial is None:
            self.error("E0415", f"automaton {a.name.text} has no `initial` mode", a.name.span)
            initial = ""
        else:
            initial = a.initial.mode.text
            resets = tuple((r.target.text, r.source.text) for r in a.initial.resets)
        trans = [t for m in modes.values() for t in m.transitions]
        inputs = sorted({t.signal for t in trans if t.signal is not None})
        outputs = sorted({e for t in trans for e in t.emits})
        return AutomatonTable(a.name.text, params, tuple(v.text for v in a.variables), initial,
                              resets, modes, tuple(inputs), tuple(outputs), a.span.line,
                              a.span.path)


def run(ctx: LowerContext) -> None:
    lw = _Automata(ctx)
    for name, auto in ctx.program.automata.items():
        ctx.automata[name] = lw.automaton(auto)
    if lw.failed:
        raise LoweringFailed


# ------------------------------------------------------------------ printing
_PREC = {"or": 1, "and": 2, "not": 3, "cmp": 4, "+": 5, "-": 5, "*": 6, "neg": 7, "atom": 8}


def show_expr(e: ast.Expr, outer: int = 0) -> str:
    """The expression as written in the spec, with only the parentheses it needs."""
    if isinstance(e, ast.Number):
        return e.text
    if isinstance(e, ast.Name):
        return e.ident.text
    if isinstance(e, ast.ObsCall):
        return f"{e.name.text}({', '.join(a.text for a in e.args)})" if e.args else e.name.text
    if isinstance(e, ast.Abs):
        return f"|{show_expr(e.operand)}|"
    if isinstance(e, ast.Neg):
        text = f"-{show_expr(e.operand, _PREC['neg'])}"
        return f"({text})" if outer > _PREC["neg"] else text
    prec = _PREC[e.op]
    text = f"{show_expr(e.left, prec)} {e.op} {show_expr(e.right, prec + 1)}"
    return f"({text})" if outer > prec else text


def show_guard(g: ast.Guard, outer: int = 0) -> str:
    """The guard as written in the spec (``|dist_x(L) - d_x| < eps_x``)."""
    if isinstance(g, ast.Compare):
        text = f"{show_expr(g.left)} {g.op} {show_expr(g.right)}"
        prec = _PREC["cmp"]
    elif isinstance(g, ast.Not):
        text = f"not {show_guard(g.operand, _PREC['not'])}"
        prec = _PREC["not"]
    else:
        prec = _PREC[g.op]
        text = f" {g.op} ".join(show_guard(o, prec + 1) for o in g.operands)
    return f"({text})" if outer > prec else text
