"""Checks of each hybrid automaton on its own (E02xx, W02xx).

Structure (initial mode, modes, targets, parameters, leader variables), flows
(a declared law per axis, on the right axis, with the right number of
vehicles), guards (declared observables and parameters), resets (a leader
variable gets a vehicle), signals (declared as signals by the interface in
force), transitions that can never fire or that compete without a priority,
modes that cannot be reached and leader variables read before they are set.
Units are :mod:`picc.check.units`; what the automaton means for its
behavior is :mod:`picc.check.roles`.
"""

from __future__ import annotations

from picc.check.guards import GuardReader, guard_text
from picc.check.model import Program
from picc.diagnostics import Diagnostics, Note, Span
from picc.syntax import ast

AXES = {"x": "longitudinal", "y": "lateral"}
LEADER_REGISTER = "ldr"     # the register set_ldr writes, readable in resets


def declared_automata(prog: Program) -> list[ast.Automaton]:
    """The main file's automata, then imported ones (first of each name)."""
    out = list(prog.spec.automata)
    out += [a for a in prog.automata.values() if a.span.path != prog.path]
    return out


def firing_order(mode: ast.Mode) -> list[ast.Transition]:
    """Transitions in the order the runtime tries them: by rank (smaller
    first), then source order (``picc/lower/lower_automata.py``)."""
    indexed = list(enumerate(mode.transitions))
    indexed.sort(key=lambda it: (rank(it[1]), it[0]))
    return [t for _, t in indexed]


def rank(t: ast.Transition) -> int:
    """A transition's priority; one without ``priority N`` ranks 0, like ``priority 0``."""
    return t.priority or 0


def where(t: ast.Transition) -> Span:
    """Where to point at a transition: its trigger signal, else its guard."""
    if t.signal is not None:
        return t.signal.span
    return t.guard.span if t.guard is not None else t.span


def param_defaults(a: ast.Automaton) -> dict[str, float]:
    out: dict[str, float] = {}
    for p in a.params:
        out.setdefault(p.name.text, p.default.value)
    return out


class _AutomatonCheck:
    def __init__(self, prog: Program, a: ast.Automaton, diags: Diagnostics) -> None:
        self.prog, self.a, self.diags = prog, a, diags
        self.params: dict[str, ast.Param] = {}
        self.vars: dict[str, ast.Ident] = {}
        self.modes: dict[str, ast.Mode] = {}
        self.reader = GuardReader(param_defaults(a))
        self.dead: set[int] = set()          # id() of transitions that never fire

    def run(self) -> None:
        self.declarations()
        for m in self.a.modes:
            self.flows(m)
            for t in m.transitions:
                self.transition(m, t)
            self.competition(m)
        self.reachability()
        self.assignment()

    # -- declarations
    def declarations(self) -> None:
        a, d = self.a, self.diags
        for p in a.params:
            first = self.params.setdefault(p.name.text, p)
            if first is not p:
                d.error("E0207", f"parameter `{p.name.text}` is declared twice in `{a.name.text}`",
                        p.name.span, Note("first declared here", first.name.span))
        for v in a.variables:
            first_v = self.vars.setdefault(v.text, v)
            if first_v is not v:
                d.error("E0208", f"leader variable `{v.text}` is declared twice",
                        v.span, Note("first declared here", first_v.span))
        for m in a.modes:
            first_m = self.modes.setdefault(m.name.text, m)
            if first_m is not m:
                d.error("E0204", f"mode `{m.name.text}` is declared twice in `{a.name.text}`",
                        m.name.span, Note("first declared here", first_m.name.span))
        if a.initial is None:
            d.error("E0202", f"automaton `{a.name.text}` has no `initial` mode; "
                    f"add `initial {a.modes[0].name.text if a.modes else 'Mode'}`", a.name.span)
        else:
            if a.initial.mode.text not in self.modes:
                d.error("E0203", f"the initial mode `{a.initial.mode.text}` is not a mode of "
                        f"`{a.name.text}`{self._modes_hint()}", a.initial.mode.span)
            self.resets(a.initial.resets)
        for extra in a.more_initials:
            d.error("E0227", f"automaton `{a.name.text}` has a second `initial`; it starts in "
                    f"one mode", extra.mode.span, Note("the first `initial`", a.initial.mode.span)
                    if a.initial else Note("an automaton has one `initial`"))

    def _modes_hint(self) -> str:
        names = ", ".join(self.modes)
        return f" (its modes: {names})" if names else " (it has no modes)"

    def leader(self, v: ast.Ident) -> bool:
        if v.text in self.vars:
            return True
        self.diags.error("E0209", f"`{v.text}` is not a leader variable of `{self.a.name.text}`; "
                         f"declare it with `var {v.text}`", v.span)
        return False

    # -- flows
    def flows(self, m: ast.Mode) -> None:
        seen: dict[str, ast.Flow] = {}
        for f in m.flows:
            var = f.variable.text
            axis = AXES.get(var)
            if axis is None:
                self.diags.error("E0213", f"`{var}'` is not a flow variable; a mode gives "
                                 f"x' (longitudinal) and y' (lateral)", f.variable.span)
            elif var in seen:
                self.diags.error("E0215", f"mode `{m.name.text}` gives `{var}'` twice",
                                 f.variable.span, Note("first given here", seen[var].span))
            else:
                seen[var] = f
            law = self.prog.laws.get(f.law.text)
            if law is None:
                self.diags.error("E0210", f"unknown law `{f.law.text}`; the interface in force "
                                 f"declares {self._laws_hint(axis)}", f.law.span)
            else:
                if axis is not None and law.axis != axis:
                    self.diags.error("E0211", f"law `{f.law.text}` is {law.axis}, but `{var}'` "
                                     f"needs a {axis} law", f.law.span,
                                     Note(f"`{f.law.text}` is declared here", law.span))
                want = len(law.params)
                if len(f.args) != want:
                    self.diags.error("E0212", f"law `{f.law.text}` takes {_count(want, 'vehicle')}"
                                     f", given {len(f.args)}", f.span,
                                     Note(f"`{f.law.text}` is declared here", law.span))
            for arg in f.args:
                self.leader(arg)
        for var, axis in AXES.items():
            if var not in seen:
                self.diags.error("E0214", f"mode `{m.name.text}` gives no {axis} law; add "
                                 f"`{var}' = {self._some_law(axis)}`", m.name.span)

    def _laws_hint(self, axis: str | None) -> str:
        laws = [n for n, m in self.prog.laws.items() if axis is None or m.axis == axis]
        return ("the laws " + ", ".join(laws)) if laws else "no laws"

    def _some_law(self, axis: str) -> str:
        for n, m in self.prog.laws.items():
            if m.axis == axis:
                return n + ("(L)" if m.params else "")
        return "law"

    # -- transitions
    def transition(self, m: ast.Mode, t: ast.Transition) -> None:
        if t.signal is not None:
            self.signal(t.signal, "reacts to")
        for e in t.emits:
            self.signal(e.signal, "emits")
        if t.guard is not None:
            self.guard(t.guard)
            if self.reader.never(t.guard):
                self.dead.add(id(t))
                self.diags.warning("W0202", f"this transition can never fire: its guard "
                                   f"`{guard_text(t.guard)}` never holds"
                                   f"{self._with_defaults(t.guard)}", t.guard.span)
        self.resets(t.resets)
        if t.become:
            if t.target.text not in self.prog.automata:
                self.diags.error("E0206", f"`become {t.target.text}`: there is no automaton "
                                 f"`{t.target.text}`", t.target.span)
            elif t.target.text == self.a.name.text:
                self.diags.error("E0206", f"`{self.a.name.text}` cannot become itself; "
                                 f"write `-> {self.a.initial.mode.text if self.a.initial else 'Mode'}`",
                                 t.target.span)
        elif t.target.text not in self.modes:
            hint = (f"; to continue in automaton `{t.target.text}` write `-> become "
                    f"{t.target.text}`" if t.target.text in self.prog.automata else
                    self._modes_hint())
            self.diags.error("E0205", f"`{t.target.text}` is not a mode of "
                             f"`{self.a.name.text}`{hint}", t.target.span)

    def _with_defaults(self, g: ast.Guard) -> str:
        used = sorted({n for n in _names(g) if n in self.params})
        if not used:
            return ""
        vals = ", ".join(f"{n} = {self.params[n].default.text}" for n in used)
        return f" with the parameters' default values ({vals})"

    def signal(self, s: ast.Ident, verb: str) -> None:
        member = self.prog.members.get(s.text)
        if member is None:
            self.diags.error("E0225", f"`{s.text}` is not a signal of the interface in force; "
                             f"an automaton {verb} signals declared with `signal {s.text}`",
                             s.span)
        elif member.kind != "signal":
            self.diags.error("E0225", f"`{s.text}` is a {member.kind}, not a signal; an "
                             f"automaton {verb} signals only", s.span,
                             Note(f"`{s.text}` is declared here", member.span))

    def resets(self, resets: tuple[ast.Reset, ...]) -> None:
        assigned: dict[str, ast.Reset] = {}
        for r in resets:
            if self.leader(r.target):
                first = assigned.setdefault(r.target.text, r)
                if first is not r:
                    self.diags.error("E0220", f"`{r.target.text}` is assigned twice in one "
                                     f"transition", r.target.span,
                                     Note("first assigned here", first.span))
            src = r.source.text
            if src == LEADER_REGISTER or src in self.vars:
                continue
            if src[0].isupper():
                self.leader(r.source)
                continue
            what = ("a parameter (a number)" if src in self.params else
                    f"a {self.prog.members[src].kind}" if src in self.prog.members else
                    "an observable (a number)" if src in self.prog.observables else
                    "not a vehicle")
            self.diags.error("E0219", f"`{r.target.text} := {src}`: a leader variable holds a "
                             f"vehicle, and `{src}` is {what}; assign a leader variable or "
                             f"`{LEADER_REGISTER}` (the leader register)", r.source.span)

    # -- guards
    def guard(self, g: ast.Guard) -> None:
        if isinstance(g, ast.Compare):
            self.expr(g.left)
            self.expr(g.right)
        elif isinstance(g, ast.BoolOp):
            for o in g.operands:
                self.guard(o)
        else:
            self.guard(g.operand)

    def expr(self, e: ast.Expr) -> None:
        if isinstance(e, ast.Number):
            return
        if isinstance(e, ast.Name):
            name = e.ident.text
            if name in self.params:
                return
            obs = self.prog.observables.get(name)
            if obs is not None:
                if obs.params:
                    self.diags.error("E0217", f"observable `{name}` takes "
                                     f"{_count(len(obs.params), 'vehicle')}: write "
                                     f"`{name}(L)`", e.span)
                return
            hint = (f"; `{name}` is a {self.prog.members[name].kind}, guards read parameters "
                    f"and observables" if name in self.prog.members else
                    f"; declare it with `param {name}: m = ...`")
            self.diags.error("E0218", f"unknown name `{name}` in a guard: it is not a parameter "
                             f"of `{self.a.name.text}`{hint}", e.span)
        elif isinstance(e, ast.ObsCall):
            obs = self.prog.observables.get(e.name.text)
            if obs is None:
                known = ", ".join(self.prog.observables) or "none"
                self.diags.error("E0216", f"unknown observable `{e.name.text}`; the interface in "
                                 f"force declares {known}", e.name.span)
            elif len(obs.params) != len(e.args):
                self.diags.error("E0217", f"observable `{e.name.text}` takes "
                                 f"{_count(len(obs.params), 'vehicle')}, given {len(e.args)}",
                                 e.span, Note(f"`{e.name.text}` is declared here", obs.span))
            for arg in e.args:
                self.leader(arg)
        elif isinstance(e, (ast.Abs, ast.Neg)):
            self.expr(e.operand)
        else:
            self.expr(e.left)
            self.expr(e.right)

    # -- competing transitions
    def competition(self, m: ast.Mode) -> None:
        ts = [t for t in m.transitions if id(t) not in self.dead]
        for i, t in enumerate(ts):
            for u in ts[:i]:
                if (t.signal.text if t.signal else None) != (u.signal.text if u.signal else None):
                    continue
                if t.guard is not None and u.guard is not None and \
                        self.reader.exclusive(t.guard, u.guard):
                    continue
                trig = f"`on {t.signal.text}`" if t.signal else "guard-only"
                if rank(t) == rank(u):
                    stated = ("neither states a priority"
                              if t.priority is None and u.priority is None else
                              f"both rank {rank(t)} (no priority counts as 0)"
                              if t.priority is None or u.priority is None else
                              f"both have priority {t.priority}")
                    self.diags.error(
                        "E0221", f"two {trig} transitions of mode `{m.name.text}` can fire "
                        f"together and {stated}; add `priority N` (smaller N fires first)",
                        where(t), Note("the other transition", where(u)))
        order = [t for t in firing_order(m) if id(t) not in self.dead]
        for i, t in enumerate(order):
            for u in order[:i]:
                same = (t.signal.text if t.signal else None) == (u.signal.text if u.signal else None)
                if not same or rank(u) == rank(t):
                    continue
                if u.guard is None or self.reader.always(u.guard):
                    self.diags.warning("W0203", "this transition can never fire: one tried before it "
                                       "with the same trigger and no guard always fires first",
                                       where(t), Note("this one pre-empts it", where(u)))
                    break

    # -- reachability
    def reachability(self) -> None:
        a = self.a
        if a.initial is None or a.initial.mode.text not in self.modes:
            return
        seen = {a.initial.mode.text}
        todo = [a.initial.mode.text]
        while todo:
            for t in self.modes[todo.pop()].transitions:
                if t.become or id(t) in self.dead or t.target.text not in self.modes:
                    continue
                if t.target.text not in seen:
                    seen.add(t.target.text)
                    todo.append(t.target.text)
        for m in a.modes:
            if m.name.text not in seen and self.modes.get(m.name.text) is m:
                self.diags.warning("W0201", f"mode `{m.name.text}` cannot be reached from the "
                                   f"initial mode `{a.initial.mode.text}`", m.name.span)

    # -- leader variables read before they are set
    def assignment(self) -> None:
        a = self.a
        if a.initial is None or a.initial.mode.text not in self.modes:
            return
        every = frozenset(self.vars)
        entry: dict[str, frozenset[str]] = {}
        start = frozenset(r.target.text for r in a.initial.resets)
        entry[a.initial.mode.text] = start
        todo = [a.initial.mode.text]
        while todo:
            name = todo.pop()
            for t in self.modes[name].transitions:
                if t.become or id(t) in self.dead or t.target.text not in self.modes:
                    continue
                out = entry[name] | {r.target.text for r in t.resets}
                old = entry.get(t.target.text, every)
                new = old & out
                if t.target.text not in entry or new != old:
                    entry[t.target.text] = new
                    todo.append(t.target.text)
        for m in a.modes:
            have = entry.get(m.name.text)
            if have is None or self.modes.get(m.name.text) is not m:
                continue
            reads: list[ast.Ident] = [arg for f in m.flows for arg in f.args]
            for t in m.transitions:
                if t.guard is not None:
                    reads += _leaders(t.guard)
                done = set(have)
                for r in t.resets:
                    if r.source.text in self.vars and r.source.text not in done:
                        reads.append(r.source)
                    done.add(r.target.text)
            for v in reads:
                if v.text in self.vars and v.text not in have:
                    self.diags.error("E0226", f"leader variable `{v.text}` may be read in mode "
                                     f"`{m.name.text}` before it is assigned; assign it on "
                                     f"every way into the mode (`/ {v.text} := ldr`)", v.span)
                    have = have | {v.text}


def _count(n: int, what: str) -> str:
    return f"no {what}" if n == 0 else f"1 {what}" if n == 1 else f"{n} {what}s"


def _exprs(g: ast.Guard) -> list[ast.Expr]:
    if isinstance(g, ast.Compare):
        return [g.left, g.right]
    if isinstance(g, ast.BoolOp):
        return [e for o in g.operands for e in _exprs(o)]
    return _exprs(g.operand)


def _walk(e: ast.Expr) -> list[ast.Expr]:
    out = [e]
    if isinstance(e, (ast.Abs, ast.Neg)):
        out += _walk(e.operand)
    elif isinstance(e, ast.BinOp):
        out += _walk(e.left) + _walk(e.right)
    return out


def _names(g: ast.Guard) -> list[str]:
    return [x.ident.text for e in _exprs(g) for x in _walk(e) if isinstance(x, ast.Name)]


def _leaders(g: ast.Guard) -> list[ast.Ident]:
    return [a for e in _exprs(g) for x in _walk(e) if isinstance(x, ast.ObsCall) for a in x.args]


def run(prog: Program, diags: Diagnostics) -> None:
    """E0201-E0221, E0225-E0227, W0201-W0203: each automaton on its own."""
    seen: dict[str, ast.Automaton] = {}
    for a in declared_automata(prog):
        first = seen.setdefault(a.name.text, a)
        if first is not a:
            diags.error("E0201", f"automaton `{a.name.text}` is declared twice", a.name.span,
                        Note("first declared here", first.name.span))
            continue
        _AutomatonCheck(prog, a, diags).run()
