"""Counterexamples in the spec's terms, as text and as a message sequence chart,
and their replay on the runtime's engine.

A counterexample found on canonical states is first made concrete: from the
instance's initial state the same steps are taken again on concrete states
(real names ``c<vehicle>.<serial>``, real vehicle numbers), choosing at each
step the successor whose canonical form is the next state of the path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from picc.can.msc import MscEvent
from picc.can.msc import render_text as msc_text
from picc.verify.model import Model
from picc.verify.state import GState, canonical, show_value, signature
from picc.verify.step import Label, Semantics


@dataclass(frozen=True)
class Step:
    """One step of a counterexample."""

    number: int
    kind: str
    vehicle: int
    peer: int | None
    behavior: str
    definition: str
    state: str
    line: int
    text: str
    label: Label
    path: str = ""          # the file ``line`` is in (a spec's import), "" the spec's own


def _weak(state: GState) -> tuple[Any, ...]:
    """A key that renaming names or permuting vehicles of a role cannot change."""
    return tuple(sorted(signature(v) for v in state))


def concretise(sem: Semantics, canon: Callable[[GState], GState], path: list[GState],
               accept: Callable[[GState], bool] | None = None,
               limit: int = 20_000, ordered: bool = False
               ) -> tuple[list[tuple[Label, GState]], GState]:
    """The canonical path ``path`` (from the canonical initial state) as concrete
    (label, state) steps from the concrete initial state.

    Canonical forms are representatives chosen by a heuristic order, so the
    concrete path is searched for: every level keeps the concrete successors
    that agree with the next path state up to renaming and permutation, and
    the first complete path whose last state satisfies ``accept`` is taken.
    """
    start = sem.initial()
    levels: list[list[tuple[GState, int, Label | None]]] = [[(start, -1, None)]]
    for target in path[1:]:
        want = _weak(target)
        nxt: list[tuple[GState, int, Label | None]] = []
        seen: set[GState] = set()
        exact: list[tuple[GState, int, Label | None]] = []
        for k, (cur, _, _) in enumerate(levels[-1]):
            for lab, st in sem.successors(cur):
                if _weak(st) != want:
                    continue
                key = canonical(st, ordered=ordered)
                if key in seen:
                    continue
                seen.add(key)
                entry = (st, k, lab)
                (exact if canon(st) == target else nxt).append(entry)
        level = exact + nxt
        if not level:
            raise RuntimeError("counterexample path could not be made concrete")
        levels.append(level[:limit])
    last = levels[-1]
    pick = next((i for i, (st, _, _) in enumerate(last) if accept is None or accept(st)), 0)
    out: list[tuple[Label, GState]] = []
    i = pick
    for depth in range(len(levels) - 1, 0, -1):
        st, parent, step = levels[depth][i]
        assert step is not None
        out.append((step, st))
        i = parent
    out.reverse()
    return out, last[pick][0]


def _vals(values: tuple[Any, ...]) -> str:
    return ", ".join(show_value(v) for v in values)


def describe(model: Model, lab: Label, number: int = 0) -> Step:
    """A label as a step people read: who did what, where in the spec (in the
    file of the behavior or automaton that did it: a spec's imports have lines
    of their own)."""
    step = _describe(model, lab, number)
    t = model.table
    if step.kind == "guard":
        path = t.automata[lab[2]].path if lab[2] in t.automata else ""
    else:
        path = t.behaviors[step.behavior].path if step.behavior in t.behaviors else ""
    return replace(step, path=path) if path else step


def _describe(model: Model, lab: Label, number: int = 0) -> Step:
    kind, addr = lab[0], lab[1]
    peer: int | None = None
    beh = defn = sname = ""
    line = 0
    if kind == "crash":
        return Step(number, kind, addr, None, "", "", "", 0,
                    f"vehicle {addr} CRASHES: it stops for good", lab)
    if kind == "discard":
        return Step(number, kind, addr, None, "", "", "", 0,
                    f"environment's answer ({_vals(lab[4])}) to `{lab[2]}` does not fit its "
                    "input: dropped", lab)
    if kind == "race":
        inner = _describe(model, lab[3], number)
        _, rname, rline = model.state_label(lab[6], lab[7])
        text = (f"{inner.text}; the withdrawn offer '{show_value(lab[4])}<{_vals(lab[5])}> "
                f"is taken all the same by vehicle {lab[2]}, {lab[6]}.{rname} (line {rline})")
        return Step(number, kind, addr, lab[2], inner.behavior, inner.definition, inner.state,
                    inner.line, text, lab)
    if kind in ("guard", "answer"):
        if kind == "guard":
            tr = lab[4]
            text = (f"automaton {lab[2]} of vehicle {addr}: `{tr.guard_text}` becomes true in "
                    f"{lab[3]} -> {'become ' if tr.become else ''}{tr.target}"
                    + (f", emits {', '.join(tr.emits)}" if tr.emits else ""))
            line = tr.line
        else:
            _, _, name, args, answer, rbeh, rst = lab
            defn, sname, line = model.state_label(rbeh, rst)
            beh = rbeh
            text = f"environment answers `{name}<{_vals(args)}>` with ({_vals(answer)})"
        return Step(number, kind, addr, None, beh, defn, sname, line, text, lab)
    beh, st = lab[2], lab[3]
    if kind in ("send", "offer"):
        beh, st = lab[3], lab[4]
    defn, sname, line = model.state_label(beh, st)
    if kind == "send":
        peer = lab[2]
        chan, values = lab[5], lab[6]
        where = "inside the vehicle" if peer == addr else f"to vehicle {peer}"
        _, rname, rline = model.state_label(lab[7], lab[8])
        text = (f"'{show_value(chan)}<{_vals(values)}> {where}, taken by {lab[7]}.{rname} "
                f"(line {rline})")
    elif kind == "offer":
        peer = lab[2]
        text = (f"'{show_value(lab[5])}<{_vals(lab[6])}> offered to vehicle {peer} "
                "(its output waits until the offer is taken)")
    elif kind == "bcast":
        got = ", ".join(map(str, lab[5])) or "nobody"
        text = f"'b<{_vals(lab[4])}> broadcast, taken by vehicle(s) {got}"
    elif kind == "cmd":
        text = f"command '{lab[4]}" + (f"<{_vals(lab[5])}>" if lab[5] else "")
    elif kind == "query":
        text = f"query {lab[4]}({_vals(lab[5])})"
    elif kind == "service":
        text = f"service request '{lab[4]}<{_vals(lab[5])}>"
    elif kind == "sigout":
        tr = lab[5]
        text = (f"signal '{lab[4]} to the automaton: " +
                (f"-> {tr.target}" if tr is not None else "DROPPED (no transition for it in this mode)"))
    elif kind == "sigin":
        text = f"takes signal {lab[4]} from the automaton"
    elif kind == "fresh":
        text = f"(new) makes {_vals(lab[4])}"
    elif kind == "match":
        text = f"match on {show_value(lab[4])}: " + ("no arm, the thread ends" if lab[5] is None else "arm taken")
    elif kind == "role":
        text = f"continues as {lab[4]}: vehicle {addr} changes role to {lab[4]}"
    elif kind == "call":
        text = f"calls {lab[4]}"
    elif kind == "after":
        text = f"after({lab[4]:g}): the delay is over"
    elif kind == "timeout":
        text = f"after({lab[4]:g}): the timeout branch is taken"
    elif kind == "tick":
        text = f"after({lab[4]:g}): the timed replication starts a copy"
    elif kind == "lost":
        text = (f"'{show_value(lab[4])}<{_vals(lab[5])}> to vehicle {lab[6]} is LOST "
                "(the CAN layer's retries run out); the thread has no timeout to go on by")
    else:
        text = kind
    return Step(number, kind, addr, peer, beh, defn, sname, line, text, lab)


def steps_of(model: Model, labels: list[Label]) -> list[Step]:
    return [describe(model, lab, n) for n, lab in enumerate(labels, 1)]


def render_text(steps: list[Step], spec_path: str = "") -> str:
    rows = []
    for s in steps:
        where = f"{s.behavior}.{s.state}" if s.behavior else "environment"
        path = s.path or spec_path
        loc = f"{path}:{s.line}" if path and s.line else (f"line {s.line}" if s.line else "")
        rows.append(f"{s.number:4d}. V{s.vehicle:<3d} {where:<22s} {loc:<28s} {s.text}")
    return "\n".join(rows)


def msc_events(steps: list[Step]) -> list[MscEvent]:
    """A counterexample as chart events of the CAN layer's renderer: messages
    between vehicles as offers and broadcasts, role changes, dropped signals,
    service answers and leader changes as notes; the time column is the step."""
    out: list[MscEvent] = []
    for s in steps:
        t = float(s.number)
        if s.kind == "send" and s.peer is not None and s.peer != s.vehicle:
            chan, values = s.label[5], s.label[6]
            vals = ", ".join(show_value(v) for v in values)
            out.append(MscEvent(t, "offer", s.vehicle, s.peer,
                                f"{show_value(chan)}<{vals}>" if values else show_value(chan)))
        elif s.kind == "bcast":
            out.append(MscEvent(t, "bcast", s.vehicle, None,
                                "<" + ", ".join(show_value(v) for v in s.label[4]) + ">"))
        elif s.kind in ("role", "answer") or (s.kind == "sigout" and s.label[5] is None) or (
                s.kind == "cmd" and s.label[4] == "set_ldr"):
            out.append(MscEvent(t, "note", s.vehicle, None, s.text))
    return out


def render_msc(steps: list[Step], vehicles: list[int]) -> str:
    """The counterexample as a message sequence chart (``picc.can.msc``)."""
    return msc_text(msc_events(steps), vehicles)
