"""Is a trace of the generated code a path of the verified model?

:func:`accepts` takes π-level events (:class:`picc.runtime.trace.Event`, from
the runtime's trace or read back from a CAN log) and searches the model for a
path that shows the same events in the same order.  Matching is exact,
fresh names included: the runtime and the model both name the *n*-th fresh
name of vehicle *a* ``Chan(a, n)``.

What is matched: a point-to-point synchronisation (the runtime's ``recv``
event, when the receiver takes the value), a broadcast sent, commands that
write state, queries, service requests and answers, signals both ways, role
changes and fresh names.  The runtime's ``send`` (an offer leaving) and
``brecv`` events are implied by those.  Inert threads (``Leader = 'drive .
Leader``) are frozen in the model, so their stateless commands are accepted
as stuttering.  Automaton transitions and the other internal steps of the
model are silent.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from picc.runtime.trace import Event
from picc.runtime.values import show
from picc.verify.model import STATEFUL_COMMANDS, Model
from picc.verify.state import GState
from picc.verify.step import Label, Semantics

SILENT = frozenset({"tau", "fork", "match", "call", "end", "guard"})
OBSERVED = frozenset({"recv", "bcast", "command", "query", "service", "answer", "sig_out",
                      "sig_in", "role", "fresh"})


@dataclass
class Acceptance:
    accepted: bool
    matched: int                    # events matched before the search gave up
    total: int
    failed_at: Event | None = None
    frontier: int = 0


def observed(model: Model, events: Iterable[Event]) -> list[Event]:
    """The events the model is matched against (see the module doc)."""
    out = []
    for e in events:
        if e.kind not in OBSERVED:
            continue
        if e.kind == "command" and e.name not in STATEFUL_COMMANDS:
            continue
        out.append(e)
    return out


def _matches(lab: Label, e: Event) -> bool:
    kind = lab[0]
    if e.kind == "recv":
        return (kind == "send" and lab[2] == e.vehicle and lab[1] == e.peer
                and lab[5] == e.chan and tuple(lab[6]) == tuple(e.values))
    if lab[1] != e.vehicle:
        return False
    if e.kind == "bcast":
        return kind == "bcast" and tuple(lab[4]) == tuple(e.values)
    if e.kind == "command":
        return kind == "cmd" and lab[4] == e.name and tuple(lab[5]) == tuple(e.values)
    if e.kind == "query":
        return kind == "query" and lab[4] == e.name and tuple(lab[5]) == tuple(e.values)
    if e.kind == "service":
        return kind == "service" and lab[4] == e.name and tuple(lab[5][1:]) == tuple(e.values)
    if e.kind == "answer":
        return kind == "answer" and tuple(lab[4]) == tuple(e.values)
    if e.kind == "sig_out":
        return kind == "sigout" and lab[4] == e.name
    if e.kind == "sig_in":
        return kind == "sigin" and lab[4] == e.name
    if e.kind == "role":
        return kind == "role" and lab[4] == e.name
    if e.kind == "fresh":
        return kind == "fresh" and tuple(lab[4]) == tuple(e.values)
    return False


def _closure(sem: Semantics, states: Iterable[GState], limit: int) -> list[GState]:
    seen: dict[GState, None] = {}
    todo = list(states)
    for s in todo:
        seen[s] = None
    while todo and len(seen) < limit:
        s = todo.pop()
        for lab, s2 in sem.successors(s):
            if lab[0] in SILENT and s2 not in seen:
                seen[s2] = None
                todo.append(s2)
    return list(seen)


def accepts(sem: Semantics, events: Iterable[Event], *, limit: int = 50_000) -> Acceptance:
    """Whether some path of the model from its initial state shows ``events``."""
    evs = observed(sem.m, events)
    frontier: list[GState] = [sem.initial()]
    for n, e in enumerate(evs):
        nxt: dict[GState, None] = {}
        for s in _closure(sem, frontier, limit):
            for lab, s2 in sem.successors(s):
                if _matches(lab, e):
                    nxt[s2] = None
        if not nxt:
            return Acceptance(False, n, len(evs), e, len(frontier))
        frontier = list(nxt)[:limit]
    return Acceptance(True, len(evs), len(evs), None, len(frontier))


def semantics_for_traces(model: Model, instance: Any) -> Semantics:
    """The model as traces are matched against it: no start-up shortcut (every
    local step of the runtime is an event to match), inert threads frozen."""
    return Semantics(model, instance, freeze_inert=True, startup=False)


# ------------------------------------------------------------ from a CAN log

def _text(lab: Label) -> str:
    if lab[0] == "send":
        vals = ", ".join(show(v) for v in lab[6])
        return f"{show(lab[5])}<{vals}>" if lab[6] else show(lab[5])
    return "<" + ", ".join(show(v) for v in lab[4]) + ">"


def bus_messages(events: Iterable[Any]) -> list[tuple[str, int, int | None, str]]:
    """The synchronisations and broadcasts of a CAN log's π events
    (:func:`picc.can.logs.read_pi_events`), in the order they happened: a
    point-to-point message counts when it is taken (its ``PI_TAKEN``)."""
    evs = list(events)
    offers: dict[tuple[int, int, str], str] = {}
    for e in evs:
        if e.kind == "offer":
            idx, _, text = e.label.partition(" ")
            offers[(e.src, e.dst, idx)] = text
    out: list[tuple[str, int, int | None, str]] = []
    for e in sorted(evs, key=lambda e: e.time):
        if e.kind == "bcast":
            out.append(("bcast", e.src, None, e.label))
        elif e.kind == "taken":
            text = offers.get((e.dst, e.src, e.label))
            if text is not None:
                out.append(("send", e.dst, e.src, text))
    return out


def accepts_bus(sem: Semantics, messages: list[tuple[str, int, int | None, str]], *,
                limit: int = 200_000) -> Acceptance:
    """Whether some path of the model shows these bus messages in this order
    (every other step of the model may happen in between)."""
    from picc.verify.state import canonical

    def on_bus(lab: Label) -> bool:
        return lab[0] == "bcast" or (lab[0] == "send" and lab[1] != lab[2])

    def close(states: list[GState]) -> list[GState]:
        seen: dict[GState, GState] = {canonical(s): s for s in states}
        todo = list(seen.values())
        while todo and len(seen) < limit:
            s = todo.pop()
            for lab, s2 in sem.successors(s):
                if not on_bus(lab):
                    k = canonical(s2)
                    if k not in seen:
                        seen[k] = s2
                        todo.append(s2)
        return list(seen.values())

    frontier = [sem.initial()]
    for n, (kind, src, dst, text) in enumerate(messages):
        nxt: dict[GState, GState] = {}
        for s in close(frontier):
            for lab, s2 in sem.successors(s):
                if (on_bus(lab) and lab[0] == kind and lab[1] == src
                        and (kind == "bcast" or lab[2] == dst) and _text(lab) == text):
                    nxt.setdefault(canonical(s2), s2)
        if not nxt:
            return Acceptance(False, n, len(messages), None, len(frontier))
        frontier = list(nxt.values())
    return Acceptance(True, len(messages), len(messages), None, len(frontier))
