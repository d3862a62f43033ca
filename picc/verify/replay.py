"""Replay a counterexample on the runtime's engine — the scheduler the
generated controllers run — and show the same behaviour.

The vehicles are :class:`picc.runtime.Vehicle` objects over the in-memory
transport.  What the verifier left to the environment is set by the
counterexample: an automaton transition guarded by physics fires exactly when
the counterexample fires it (its guard is replaced by an oracle the replay
opens), and each service request is answered with the counterexample's answer
at its place.  The replay holds back vehicles, as arbitrary delays on a bus
may: at each turn it steps one control period of the vehicle whose event
comes next in the counterexample (and, for a synchronisation, first the
sender, so that its offer is on the bus).

Every π event the engine produces is matched against the counterexample's
events of the same vehicle in order (:mod:`picc.verify.conformance`
decides which events are observed); the replay reports whether all of them
appeared, in the same per-vehicle order, and the engine's threads at the end.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from picc.runtime.engine import Vehicle
from picc.runtime.ir import AutomatonTable, ModeTable, ProgramTable, TransitionTable
from picc.runtime.memory import MemoryTransport
from picc.runtime.trace import Event
from picc.runtime.transport import Offer
from picc.runtime.values import Vid
from picc.verify.conformance import _matches, observed
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.step import Label, Semantics

OBSERVABLE_LABELS = frozenset({"send", "bcast", "cmd", "query", "service", "answer", "sigout",
                               "sigin", "role", "fresh"})


class _Oracle:
    """Observations of one vehicle that also say which guarded transitions may fire."""

    def __init__(self) -> None:
        self.open: set[tuple[str, str, int]] = set()

    def observe(self, name: str, *args: object) -> float:
        return 0.0


def _oracle_guard(key: tuple[str, str, int]) -> Any:
    def guard(obs: Any, params: Any, lv: Any) -> bool:
        if isinstance(obs, _Oracle) and key in obs.open:
            obs.open.discard(key)
            return True
        return False
    return guard


def controlled(table: ProgramTable) -> ProgramTable:
    """``table`` with every guard replaced by an oracle the replay opens."""
    automata: dict[str, AutomatonTable] = {}
    for name, at in table.automata.items():
        modes: dict[str, ModeTable] = {}
        for mname, mt in at.modes.items():
            trs: list[TransitionTable] = []
            for tr in mt.transitions:
                if tr.guard is not None:
                    tr = replace(tr, guard=_oracle_guard((name, mname, tr.line)))
                trs.append(tr)
            modes[mname] = replace(mt, transitions=tuple(trs))
        automata[name] = replace(at, modes=modes)
    return replace(table, automata=automata)


def _is_lit(values: tuple[Any, ...]) -> tuple[Any, ...]:
    return tuple(values)


class _HeldBus(MemoryTransport):
    """The in-memory bus with offers held back (a bus may delay any frame) until
    the replay releases the one the counterexample's next synchronisation
    takes: a receiver with several offers waiting then takes them in the
    counterexample's order, not in the order they were sent."""

    def __init__(self) -> None:
        super().__init__()
        self.held: list[tuple[Any, Any, Any]] = []

    def _route(self, src: Any, m: Any, now: float) -> None:
        if type(m) is Offer:
            self.held.append((src, m, now))
            return
        super()._route(src, m, now)

    def release(self, sender: int, receiver: int, chan: Any) -> None:
        for k, (src, m, now) in enumerate(self.held):
            if m.src == sender and m.dst == receiver and m.chan == chan:
                del self.held[k]
                super()._route(src, m, now)
                return


@dataclass
class Replay:
    """What the engine did under the counterexample's schedule."""

    events: list[Event]
    expected: int                       # observable events in the counterexample
    matched: int                        # of them, seen from the engine in per-vehicle order
    diverged: Event | None = None       # the first engine event out of the counterexample's order
    threads: dict[int, list[str]] = field(default_factory=dict)   # vehicle -> thread states
    committed: dict[int, int] = field(default_factory=dict)       # vehicle -> committed threads
    peak: dict[int, int] = field(default_factory=dict)  # vehicle -> most committed threads at once
    skipped: list[Label] = field(default_factory=list)  # steps the engine did not take in time

    @property
    def same(self) -> bool:
        return self.diverged is None and self.matched == self.expected


def _expected_event(lab: Label) -> tuple[int, Any]:
    """(vehicle whose event it is, label) for an observable counterexample step."""
    if lab[0] == "send":
        return lab[2], lab         # the receiver takes it: its `recv` event
    return lab[1], lab


def replay(table: ProgramTable, instance: Instance, labels: list[Label], *,
           max_turns: int = 10_000) -> Replay:
    model = Model(table)
    sem = Semantics(model, instance)
    sem.initial()
    labels = sem.startup_labels + list(labels)
    prog = controlled(table)
    net = _HeldBus()
    oracles = {v.addr: _Oracle() for v in instance.vehicles}
    vehicles = {v.addr: Vehicle(prog, v.addr, v.role, net.endpoint(v.addr),
                                leader=Vid(v.leader) if v.leader is not None else None)
                for v in instance.vehicles}
    # the counterexample's observable steps and environment steps, in order
    script: list[Label] = [lab for lab in labels if lab[0] in OBSERVABLE_LABELS | {"guard"}
                           and not (lab[0] == "cmd" and model.info[lab[2]].inert[lab[3]])]
    expected = [lab for lab in script if lab[0] != "guard"]
    per_vehicle: dict[int, list[Label]] = {a: [] for a in vehicles}
    for lab in expected:
        per_vehicle[_expected_event(lab)[0]].append(lab)
    seen = {a: 0 for a in vehicles}
    requests: dict[int, list[tuple[int, tuple[Any, ...]]]] = {a: [] for a in vehicles}
    events: list[Event] = []
    now = 0.0
    pos = 0                       # next script entry
    diverged: Event | None = None

    peak = {a: 0 for a in vehicles}

    def committed_now(v: Vehicle) -> int:
        return sum(1 for t in v.threads if t.status_name != "done"
                   and model.info[t.behavior].committed[t.pc])

    def step(addr: int) -> None:
        nonlocal now, diverged
        now += 0.01
        out = vehicles[addr].step(now, oracles[addr])
        peak[addr] = max(peak[addr], committed_now(vehicles[addr]))
        requests[addr].extend((r.token, tuple(r.args)) for r in out.requests)
        for e in observed(model, out.events):
            events.append(e)
            want = per_vehicle[e.vehicle]
            k = seen[e.vehicle]
            hit = next((j for j in range(k, len(want)) if _matches(want[j], e)), None)
            if hit is not None:
                if hit != k and diverged is None:
                    diverged = e          # same events, another order within the vehicle
                want.insert(k, want.pop(hit))
                seen[e.vehicle] = k + 1
            elif diverged is None:
                diverged = e

    def done(lab: Label) -> bool:
        a = _expected_event(lab)[0]
        return lab not in per_vehicle[a][seen[a]:]

    # start-up: the model starts every vehicle at once (its local steps first); the
    # engine needs a period per call for them.  Vehicles whose start-up leads
    # straight into a broadcast wait for their turn in the script.
    startup_of = {a: 0 for a in vehicles}
    for lab in sem.startup_labels:
        if lab[0] in OBSERVABLE_LABELS:
            startup_of[_expected_event(lab)[0]] += 1
    eager = [a for a in vehicles
             if not (len(per_vehicle[a]) > startup_of[a]
                     and per_vehicle[a][startup_of[a]][0] == "bcast")]
    for _ in range(10):
        for a in eager:
            step(a)
    n_startup = sum(1 for lab in sem.startup_labels if lab[0] in OBSERVABLE_LABELS)
    self_stuck: list[Label] = []
    pos = n_startup if all(seen[a] >= startup_of[a] for a in eager) else 0
    turns = 0
    stall = 0
    last = -1
    while pos < len(script) and turns < max_turns:
        turns += 1
        stall = stall + 1 if pos == last else 0
        last = pos
        if stall > 50:            # the engine cannot take this step here: skip it
            self_stuck.append(script[pos])
            pos += 1
            continue
        lab = script[pos]
        if lab[0] == "guard":
            oracles[lab[1]].open.add((lab[2], lab[3], lab[4].line))
            step(lab[1])
            pos += 1
            continue
        if lab[0] == "answer" and not done(lab):
            pending = requests[lab[1]]
            k = next((i for i, (_, args) in enumerate(pending) if args == tuple(lab[3])), None)
            if k is not None:
                vehicles[lab[1]].answer(pending.pop(k)[0], lab[4])
        if done(lab):
            pos += 1
            continue
        owner = _expected_event(lab)[0]
        if lab[0] == "bcast":
            for r in lab[5]:      # receivers get a period to have their listeners ready
                step(r)
        if lab[0] == "send" and lab[1] != owner:
            step(lab[1])          # the sender's offer goes out first
            net.release(lab[1], owner, lab[5])
        step(owner)
        while pos < len(script) and script[pos][0] != "guard" and done(script[pos]):
            pos += 1
    for _ in range(5):            # let what is left settle: a deadlock stays put
        for a in vehicles:
            step(a)
    threads = {a: [f"{t.behavior}.{t.state.name}" for t in v.threads if t.status_name != "done"]
               for a, v in vehicles.items()}
    committed = {a: committed_now(v) for a, v in vehicles.items()}
    return Replay(events, len(expected), sum(seen.values()), diverged, threads, committed,
                  peak, self_stuck)
