"""What a behavior does with its automaton: the signals it sends and waits for,
and the behaviors it continues into.

Used by the role checks, ``picc check --explain-roles`` and ``picc graph``.
A signal is a free name of the behavior (not a parameter, not bound by
``new`` or an input) that the interface in force declares as a ``signal``.
By ``semantics.md``, a π output of a signal (``'align_start``) is an input of
the automaton and a π input (``align_done``) is an output of the automaton.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from picc.check.model import Program
from picc.check.walk import analyse
from picc.diagnostics import Span
from picc.syntax import ast


@dataclass(frozen=True, slots=True)
class SignalUse:
    """One occurrence of a signal as a prefix; ``sends`` for a π output."""

    name: str
    sends: bool
    span: Span


@dataclass(frozen=True, slots=True)
class Continuation:
    """A call in ``behavior``'s ``definition`` that instantiates another
    behavior's entry point (a change of role)."""

    behavior: str
    definition: str
    target: str
    call: ast.Call


@dataclass
class BehaviorUse:
    """All signal uses and continuations of one behavior, in source order."""

    behavior: str
    signals: list[SignalUse] = field(default_factory=list)
    continuations: list[Continuation] = field(default_factory=list)

    def sent(self) -> dict[str, SignalUse]:
        """Signals the behavior outputs (automaton inputs): first use of each."""
        out: dict[str, SignalUse] = {}
        for s in self.signals:
            if s.sends:
                out.setdefault(s.name, s)
        return out

    def received(self) -> dict[str, SignalUse]:
        """Signals the behavior inputs (automaton outputs): first use of each."""
        out: dict[str, SignalUse] = {}
        for s in self.signals:
            if not s.sends:
                out.setdefault(s.name, s)
        return out


def behavior_use(prog: Program, name: str) -> BehaviorUse:
    """Signal uses and continuations of behavior ``name``, read off the process
    checks' shared scope walk (:func:`picc.check.walk.analyse`): a signal use is
    a free-channel use whose interface member is a signal, a continuation a call
    that resolves into another behavior."""
    use = BehaviorUse(name)
    for info in analyse(prog).defs:
        if info.behavior != name:
            continue
        for ch in info.channels:
            member = prog.members.get(ch.channel.text)
            if member is not None and member.kind == "signal":
                use.signals.append(SignalUse(ch.channel.text, ch.direction == "out",
                                             ch.channel.span))
        for call, target in info.calls:
            if target is not None and target[0] != name:
                use.continuations.append(
                    Continuation(name, info.definition.name.text, target[0], call))
    use.signals.sort(key=lambda s: (s.span.line, s.span.column))
    use.continuations.sort(key=lambda c: (c.call.span.line, c.call.span.column))
    return use


def automaton_inputs(a: ast.Automaton) -> dict[str, ast.Ident]:
    """Signals the automaton reacts to (``on s``): first occurrence of each."""
    out: dict[str, ast.Ident] = {}
    for m in a.modes:
        for t in m.transitions:
            if t.signal is not None:
                out.setdefault(t.signal.text, t.signal)
    return out


def automaton_outputs(a: ast.Automaton) -> dict[str, ast.Ident]:
    """Signals the automaton emits (``/ s``): first occurrence of each."""
    out: dict[str, ast.Ident] = {}
    for m in a.modes:
        for t in m.transitions:
            for e in t.emits:
                out.setdefault(e.signal.text, e.signal)
    return out
