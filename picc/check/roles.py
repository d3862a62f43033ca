"""Checks of roles: each behavior bound to one automaton, and the two agree
(E0306-E0314, W0301-W0303).

By ``semantics.md`` an automaton input is a π output of its behavior
(``'align_start``) and an automaton output is a π input (``align_done``).
So every signal a behavior sends must be one its automaton reacts to
(``on s``), every signal it waits for one its automaton emits (``/ s``), and
the reverse holds as a warning (a transition on a signal the behavior never
sends can never fire).  A behavior that continues into another behavior's
entry point changes role: its automaton must ``become`` the automaton of
the new role, and an automaton's ``become X`` must match such a continuation.

A spec with no automaton and no role is a process-only spec: nothing is
bound, signals are left to the environment (the verifier answers them after
arbitrary delays), and none of these checks apply.  As soon as a spec
declares an automaton or a role, every behavior needs a role.
"""

from __future__ import annotations

from picc.check.automata import declared_automata
from picc.check.model import Program
from picc.check.signals import BehaviorUse, automaton_inputs, automaton_outputs, behavior_use
from picc.diagnostics import Diagnostics, Note
from picc.syntax import ast


def declared_roles(prog: Program) -> list[ast.Role]:
    out = list(prog.spec.roles)
    out += [r for r in prog.roles.values() if r.span.path != prog.path]
    return out


def _becomes(a: ast.Automaton) -> list[ast.Transition]:
    return [t for m in a.modes for t in m.transitions if t.become]


def run(prog: Program, diags: Diagnostics) -> None:
    """Bindings, signal agreement and role changes."""
    roles = declared_roles(prog)
    automata = declared_automata(prog)
    if not roles and not automata:
        return
    bound: dict[str, ast.Role] = {}
    for r in roles:
        ok = True
        if r.behavior.text not in prog.behaviors:
            diags.error("E0306", f"`role {r.behavior.text}`: there is no behavior "
                        f"`{r.behavior.text}`", r.behavior.span)
            ok = False
        if r.automaton.text not in prog.automata:
            diags.error("E0307", f"`role {r.behavior.text} : {r.automaton.text}`: there is no "
                        f"automaton `{r.automaton.text}`", r.automaton.span)
            ok = False
        first = bound.get(r.behavior.text)
        if first is not None:
            diags.error("E0308", f"behavior `{r.behavior.text}` is bound twice; a behavior has "
                        f"one automaton", r.behavior.span,
                        Note("first bound here", first.behavior.span))
            continue
        if ok:
            bound[r.behavior.text] = r
    unbound_hint = automata[0].name.text if automata else "Automaton"
    for name, beh in prog.behaviors.items():
        if name not in bound and not any(r.behavior.text == name for r in roles):
            diags.error("E0309", f"behavior `{name}` is bound to no automaton; add "
                        f"`role {name} : {unbound_hint}`", beh.name.span)
    # a vehicle whose automaton `become`s another keeps its threads: the
    # signals they send may reach the new automaton too, and the signals they
    # wait for may be the new automaton's to emit
    inherited: dict[str, set[str]] = {}
    awaited: dict[str, set[str]] = {}
    uses = {name: behavior_use(prog, name) for name in bound}
    for name, r in bound.items():
        for t in _becomes(prog.automata[r.automaton.text]):
            inherited.setdefault(t.target.text, set()).update(uses[name].sent())
            awaited.setdefault(t.target.text, set()).update(uses[name].received())
    for name, r in bound.items():
        a = prog.automata[r.automaton.text]
        use = uses[name]
        _signals(prog, name, a, use, diags, inherited.get(a.name.text, set()),
                 awaited.get(a.name.text, set()))
        _role_change(prog, name, a, use, diags)
    targets = {t.target.text for a in automata for t in _becomes(a)}
    used = {r.automaton.text for r in roles}
    for a in automata:
        if a.name.text not in used and a.name.text not in targets \
                and prog.automata.get(a.name.text) is a:
            diags.warning("W0303", f"automaton `{a.name.text}` is bound to no behavior; add "
                          f"`role Behavior : {a.name.text}`", a.name.span)


def _signals(prog: Program, name: str, a: ast.Automaton, use: BehaviorUse,
             diags: Diagnostics, inherited: frozenset[str] | set[str] = frozenset(),
             awaited: frozenset[str] | set[str] = frozenset()) -> None:
    ins, outs = automaton_inputs(a), automaton_outputs(a)
    sent, received = use.sent(), use.received()
    an = a.name.text
    for s, u in sent.items():
        if s in ins:
            continue
        if s in outs:
            diags.error("E0312", f"`{name}` sends `{s}`, but `{s}` is an output of automaton "
                        f"`{an}` (it emits it); the behavior waits for it: write `{s}`, "
                        f"not `'{s}`", u.span, Note(f"`{an}` emits `{s}` here", outs[s].span))
        else:
            diags.error("E0310", f"`{name}` sends `{s}` to its automaton, but `{an}` never "
                        f"reacts to it; add a transition `on {s} -> Mode`", u.span)
    for s, u in received.items():
        if s in outs:
            continue
        if s in ins:
            diags.error("E0312", f"`{name}` waits for `{s}`, but `{s}` is an input of automaton "
                        f"`{an}` (it reacts to it); the behavior sends it: write `'{s}`, "
                        f"not `{s}`", u.span, Note(f"`{an}` reacts to `{s}` here", ins[s].span))
        else:
            diags.error("E0311", f"`{name}` waits for `{s}` from its automaton, but `{an}` "
                        f"never emits it; add `/ {s}` to a transition", u.span)
    signals = {n for n, mem in prog.members.items() if mem.kind == "signal"}
    for m in a.modes:
        for t in m.transitions:
            if t.signal is not None and t.signal.text in signals \
                    and t.signal.text not in sent and t.signal.text not in received \
                    and t.signal.text not in inherited:
                diags.warning("W0301", f"this transition can never fire: behavior `{name}` "
                              f"never sends `{t.signal.text}` (`'{t.signal.text}`)",
                              t.signal.span)
            for e in t.emits:
                if e.signal.text in signals and e.signal.text not in received \
                        and e.signal.text not in sent and e.signal.text not in awaited:
                    diags.warning("W0302", f"`{an}` emits `{e.signal.text}`, but behavior "
                                  f"`{name}` never waits for it", e.signal.span)


def _role_change(prog: Program, name: str, a: ast.Automaton, use: BehaviorUse,
                 diags: Diagnostics) -> None:
    becomes = {t.target.text: t for t in _becomes(a)}
    reached: set[str] = set()
    for c in use.continuations:
        target_aut = prog.automaton_of(c.target)
        if target_aut is None:
            continue                      # E0309 or E0307 says why
        reached.add(target_aut.name.text)
        if target_aut is a or target_aut.name.text in becomes:
            continue
        diags.error("E0313", f"`{c.definition}` continues as behavior `{c.target}` (role "
                    f"`{target_aut.name.text}`), but automaton `{a.name.text}` never becomes "
                    f"`{target_aut.name.text}`; end its last mode with `-> become "
                    f"{target_aut.name.text}`", c.call.span,
                    Note(f"`{c.target}` is bound here", prog.roles[c.target].span))
    for target, t in becomes.items():
        if target in reached or target not in prog.automata:
            continue
        owners = [r.behavior.text for r in prog.roles.values() if r.automaton.text == target]
        hint = (f"continue into `{owners[0]}` (write `... . {owners[0]}`)" if owners else
                f"no behavior has the role `{target}`: add `role Behavior : {target}`")
        diags.error("E0314", f"`{a.name.text}` becomes `{target}`, but behavior `{name}` never "
                    f"continues into a behavior bound to `{target}`; {hint}", t.target.span)


# ------------------------------------------------------------ explain-roles

def _side(names: list[str], automaton: set[str], behavior: set[str]) -> str:
    if not names:
        return "none"
    parts = []
    for s in names:
        if s not in automaton:
            parts.append(f"{s} (behavior only)")
        elif s not in behavior:
            parts.append(f"{s} (automaton only)")
        else:
            parts.append(s)
    return ", ".join(parts)


def explain_roles(prog: Program) -> str:
    """Per role: behavior, automaton, and the signals derived from both sides.

    ``Inputs`` are the automaton's inputs (signals the behavior sends, ``'s``,
    and the automaton reacts to); ``Outputs`` the automaton's outputs (it
    emits them, the behavior waits for them).  A signal only one side has is
    marked; the checks report it as an error or warning.
    """
    lines: list[str] = []
    roles = declared_roles(prog)
    if not roles:
        return "no roles: the spec binds no behavior to an automaton\n"
    for r in roles:
        if prog.roles.get(r.behavior.text) is not r:
            continue
        a = prog.automata.get(r.automaton.text)
        lines.append(f"role {r.behavior.text} : {r.automaton.text}")
        if a is None or r.behavior.text not in prog.behaviors:
            lines.append("    (unknown behavior or automaton)")
            continue
        use = behavior_use(prog, r.behavior.text)
        a_in, a_out = set(automaton_inputs(a)), set(automaton_outputs(a))
        b_out, b_in = set(use.sent()), set(use.received())
        inputs = sorted(a_in | b_out)
        outputs = sorted(a_out | b_in)
        lines.append(f"    behavior {r.behavior.text}, automaton {a.name.text}")
        lines.append(f"    Inputs: {_side(inputs, a_in, b_out)}; "
                     f"Outputs: {_side(outputs, a_out, b_in)}")
        for c in use.continuations:
            ta = prog.automaton_of(c.target)
            label = ta.name.text if ta else "?"
            lines.append(f"    continues as {c.target} (line {c.call.span.line}): {a.name.text} "
                         f"becomes {label}")
    return "\n".join(lines) + "\n"
