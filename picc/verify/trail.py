"""Is a SPIN counterexample a path of picc's model?

The Promela export (:mod:`picc.verify.promela`) prints a line ``@E kind
vehicle ...`` at every step that shows in the π-calculus: a synchronisation
(printed by the receiver, with the sender, the channel and the values; sender
0 is the environment answering a service request), a broadcast, a signal to
the automaton (``sigout``, or ``sigdrop`` when it is dropped), a role change,
a fresh name, ``set_ldr``, a nondeterministic query, a lost offer and a crash.  Replaying SPIN's
trail (``spin -t``) gives these lines in the order the trail takes them;
:func:`accepts_trail` searches picc's model (:class:`~picc.verify.step.Semantics`
without reductions or the start-up shortcut) for a path that shows the same
events in the same order, every other step of the model silent in between,
and that ends where the property SPIN reported fails.

Values are the export's ints: 0 none, 1/2 False/True, ``10 + a`` vehicle a,
``100 + c`` SPIN channel c.  The k-th fresh name a vehicle makes is
``Chan(vehicle, k)`` in picc (its serial), so SPIN's channel numbers are
mapped from the ``fresh`` lines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from picc.runtime.values import Chan, Vid
from picc.verify.model import Model
from picc.verify.promela import signal_names
from picc.verify.properties import blocked_threads, committed_count, lost_threads, orphans_in
from picc.verify.state import GState
from picc.verify.step import Label, Semantics

OBSERVED = frozenset({"send", "answer", "bcast", "sigout", "role", "fresh", "cmd", "query",
                      "lost", "race", "crash"})


@dataclass
class TrailCheck:
    accepted: bool
    matched: int                 # events matched
    total: int
    reason: str = ""


def parse(lines: list[str]) -> tuple[list[tuple[str, tuple[int, ...]]], dict[int, Chan]]:
    """The events as (kind, ints), and SPIN channel number -> picc name."""
    events = []
    chans: dict[int, Chan] = {}
    serial: dict[int, int] = {}
    for line in lines:
        parts = line.split()
        if not parts:
            continue
        kind, nums = parts[0], tuple(int(x) for x in parts[1:])
        if kind == "fresh":
            me = nums[0]
            for v in nums[1:]:
                serial[me] = serial.get(me, 0) + 1
                chans[v - 100] = Chan(me, serial[me])
        events.append((kind, nums))
    return events, chans


class _Encoder:
    def __init__(self, chans: dict[int, Chan]) -> None:
        self.ids = {c: k for k, c in chans.items()}

    def enc(self, v: Any) -> int:
        if v is None:
            return 0
        if v is True:
            return 2
        if v is False:
            return 1
        if isinstance(v, Vid):
            return 10 + v.addr
        if isinstance(v, Chan):
            k = self.ids.get(v)
            return -1 if k is None else 100 + k
        return -2

    def vals(self, values: tuple[Any, ...], n: int) -> tuple[int, ...]:
        out = tuple(self.enc(v) for v in values) + (0,) * n
        return out[:n]


class _Matcher:
    def __init__(self, model: Model, chans: dict[int, Chan]) -> None:
        self.m = model
        self.e = _Encoder(chans)
        self.roles = {b: i + 1 for i, b in enumerate(sorted(model.table.behaviors))}
        self.signals = signal_names(model.table)

    def observed(self, lab: Label) -> bool:
        k = lab[0]
        if k == "cmd":
            return lab[4] == "set_ldr"
        if k == "query":
            return lab[4] not in ("get_id", "get_ldr")
        return k in OBSERVED

    def matches(self, lab: Label, ev: tuple[str, tuple[int, ...]]) -> bool:
        kind, nums = ev
        k = lab[0]
        if kind == "send":
            sender, receiver, chan, vals = nums[0], nums[1], nums[2], nums[3:]
            if sender == 0:
                return (k == "answer" and lab[1] == receiver
                        and self.e.vals(tuple(lab[4]), len(vals)) == vals)
            if k == "race":
                # a withdrawn offer taken as another branch commits
                return (lab[1] == sender and lab[2] == receiver and not self.observed(lab[3])
                        and self.e.enc(lab[4]) == chan
                        and self.e.vals(tuple(lab[5]), len(vals)) == vals)
            return (k == "send" and lab[1] == sender and lab[2] == receiver
                    and self.e.enc(lab[5]) == chan and self.e.vals(tuple(lab[6]), len(vals)) == vals)
        me = nums[0]
        if lab[1] != me:
            return False
        if kind == "crash":
            return k == "crash"
        if kind == "lost":
            return k == "lost" and self.e.enc(lab[4]) == nums[1]
        if kind == "bcast":
            return k == "bcast" and self.e.vals(tuple(lab[4]), len(nums) - 1) == nums[1:]
        if kind in ("sigout", "sigdrop"):
            return (k == "sigout" and 0 <= nums[1] < len(self.signals)
                    and lab[4] == self.signals[nums[1]] and (lab[5] is None) == (kind == "sigdrop"))
        if kind == "role":
            return k == "role" and self.roles.get(lab[4]) == nums[1]
        if kind == "fresh":
            return k == "fresh" and self.e.vals(tuple(lab[4]), len(nums) - 1) == nums[1:]
        if kind == "set_ldr":
            return k == "cmd" and lab[4] == "set_ldr" and self.e.vals(tuple(lab[5]), 1) == nums[1:]
        if kind == "query":
            return (k == "query" and lab[4] not in ("get_id", "get_ldr")
                    and self.e.vals(tuple(lab[5]), len(nums) - 1) == nums[1:])
        return False


def _closure(sem: Semantics, mt: _Matcher, states: list[GState], limit: int
             ) -> tuple[list[GState], dict[GState, list[tuple[Label, GState]]]]:
    seen: dict[GState, None] = dict.fromkeys(states)
    succ: dict[GState, list[tuple[Label, GState]]] = {}
    todo = list(states)
    while todo and len(seen) < limit:
        s = todo.pop()
        steps = succ[s] = list(sem.successors(s))
        for lab, s2 in steps:
            if not mt.observed(lab) and s2 not in seen:
                seen[s2] = None
                todo.append(s2)
    for s in seen:
        if s not in succ:
            succ[s] = list(sem.successors(s))
    return list(seen), succ


def violates(model: Model, prop: str, s: GState, steps: list[tuple[Label, GState]]) -> bool:
    """Whether ``s`` (with its successors) is where ``prop`` fails."""
    terminal = all(s2 == s or lab[0] == "crash" for lab, s2 in steps)
    if prop == "no_deadlock":
        return terminal and bool(blocked_threads(model, s))
    if prop == "exclusive_cooperation":
        return any(committed_count(model, v) > 1 for v in s)
    if prop == "no_orphan_message":
        return terminal and bool(orphans_in(model, s))
    if prop == "no_stuck_thread":
        return bool(lost_threads(s)) or (terminal and bool(blocked_threads(model, s)))
    return False


def accepts_trail(sem: Semantics, lines: list[str], prop: str, *, limit: int = 200_000
                  ) -> TrailCheck:
    """Whether some path of ``sem`` shows the trail's events and ends where
    ``prop`` fails (for no_orphan_message a dropped signal, the trail's last
    event, is such an end)."""
    events, chans = parse(lines)
    mt = _Matcher(sem.m, chans)
    frontier: list[GState] = [sem.initial()]
    for n, ev in enumerate(events):
        states, succ = _closure(sem, mt, frontier, limit)
        nxt: dict[GState, None] = {}
        for s in states:
            for lab, s2 in succ[s]:
                if mt.matches(lab, ev):
                    nxt[s2] = None
            if ev[0] == "crash" and not any(lab[0] == "crash" and lab[1] == ev[1][0]
                                            for lab, _ in succ[s]):
                nxt[s] = None     # the vehicle has nothing left to stop: picc has no step
        if not nxt:
            return TrailCheck(False, n, len(events),
                              f"event {n + 1} ({ev[0]} {' '.join(map(str, ev[1]))}) is no step "
                              "of the model from where the events before it lead")
        frontier = list(nxt)
    if prop == "no_orphan_message" and events and events[-1][0] == "sigdrop":
        return TrailCheck(True, len(events), len(events))
    states, succ = _closure(sem, mt, frontier, limit)
    if any(violates(sem.m, prop, s, succ[s]) for s in states):
        return TrailCheck(True, len(events), len(events))
    return TrailCheck(False, len(events), len(events),
                      f"every event is matched, but no state where {prop} fails follows")


def trail_semantics(model: Model, instance: Any, services: str = "rule",
                    faults: frozenset[str] = frozenset()) -> Semantics:
    """The model as trails are matched against it: every step explicit (no
    start-up shortcut), inert threads frozen as the export leaves them out."""
    return Semantics(model, instance, services=services, freeze_inert=True, startup=False,
                     faults=faults)


__all__ = ["TrailCheck", "accepts_trail", "parse", "trail_semantics", "violates"]
