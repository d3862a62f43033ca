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


# ---------------------------------------------------------------- periodic
# A counterexample of ``picc verify --schedule periodic`` is a list of periods
# (``("period", vehicle, long wait, service answer, steps, (automaton, mode))``);
# replaying it steps the engine's vehicles one period each in that order.

LONG_WAIT_PAD_S = 1.0       # a long wait: past every timeout of the spec by this much
SHORT_PERIOD_S = 1e-6       # any other period: no timer falls due


class _PeriodEndpoint:
    __slots__ = ("addr", "bus", "inbox")

    def __init__(self, bus: _PeriodBus, addr: int) -> None:
        self.bus = bus
        self.addr = addr
        self.inbox: list[Any] = []

    def send(self, m: Any, now: float) -> None:
        self.bus.route(self.addr, m)

    def poll(self, now: float) -> list[Any]:
        out, self.inbox = self.inbox, []
        return out

    def failed(self) -> tuple[()]:
        return ()


class _PeriodBus:
    """A zero-latency bus: what a vehicle hands out in its period is at its
    receivers for their next period, except offers, which it holds until the
    replay releases them (a bus may delay any frame): a receiver then takes
    waiting offers in the counterexample's order."""

    def __init__(self, addrs: list[int]) -> None:
        self.endpoints = {a: _PeriodEndpoint(self, a) for a in addrs}
        self.held: list[Offer] = []
        self.starting: list[tuple[int, Any]] | None = []    # broadcasts of first periods

    def started(self) -> None:
        """Every vehicle ran its first period: their broadcasts go out."""
        held, self.starting = self.starting or [], None
        for src, m in held:
            self.route(src, m)

    def route(self, src: int, m: Any) -> None:
        if type(m) is Offer:
            self.held.append(m)
        elif type(m).__name__ == "Broadcast" and self.starting is not None:
            self.starting.append((src, m))
        elif type(m).__name__ == "Broadcast":
            for a, ep in self.endpoints.items():
                if a != src:
                    ep.inbox.append(m)
        else:
            dst = self.endpoints.get(m.dst)
            if dst is not None:
                dst.inbox.append(m)

    def release(self, src: int, dst: int, chan: Any, values: tuple[Any, ...]) -> bool:
        for k, o in enumerate(self.held):
            if o.src == src and o.dst == dst and o.chan == chan and tuple(o.values) == values:
                del self.held[k]
                self.endpoints[dst].inbox.append(o)
                return True
        return False


class _Queries:
    """Queries other than get_id/get_ldr answered as the counterexample has them."""

    def __init__(self) -> None:
        self.answers: list[tuple[str, tuple[Any, ...]]] = []

    def query(self, name: str, vehicle: Any) -> tuple[Any, ...]:
        for k, (n, vals) in enumerate(self.answers):
            if n == name:
                del self.answers[k]
                return vals
        raise RuntimeError(f"query {name}: the counterexample has no answer for it here")


def _expected(sub: Label, addr: int) -> list[tuple[Any, ...]]:
    """The engine events a step of a period of vehicle ``addr`` shows."""
    k = sub[0]
    if k == "send":
        chan, values = sub[5], tuple(sub[6])
        if sub[1] == sub[2]:
            return [("send", chan, values, addr), ("recv", chan, values, addr)]
        return [("recv", chan, values, sub[1])]
    if k == "offer":
        return [("send", sub[5], tuple(sub[6]), sub[2])]
    if k == "bcast":
        return [("bcast", tuple(sub[4]))]
    if k == "cmd":
        return [("command", sub[4], tuple(sub[5]))]
    if k == "query":
        return [("query", sub[4], tuple(sub[5]))]
    if k == "service":
        return [("service", sub[4], tuple(sub[5][1:]))]
    if k == "answer":
        return [("answer", tuple(sub[4]))]
    if k == "sigout":
        return [("sig_out", sub[4])]
    if k in ("sigin", "role"):
        return [({"sigin": "sig_in"}.get(k, k), sub[4])]
    if k == "fresh":
        return [("fresh", tuple(sub[4]))]
    if k == "timeout":
        return [("timeout",)]
    return []


def _engine_event(e: Event) -> tuple[Any, ...] | None:
    k = e.kind
    if k in ("send", "recv"):
        return (k, e.chan, tuple(e.values), e.peer)
    if k == "bcast":
        return (k, tuple(e.values))
    if k == "brecv":
        return (k, tuple(e.values), e.peer)
    if k in ("command", "query", "service"):
        return (k, e.name, tuple(e.values))
    if k in ("answer", "fresh"):
        return (k, tuple(e.values))
    if k in ("sig_out", "sig_in", "role"):
        return (k, e.name)
    if k == "timeout":
        return (k,)
    return None                     # withdraw: the schedule's offers are never withdrawn


def show_event(ev: tuple[Any, ...]) -> str:
    from picc.verify.state import show_value

    def vals(vs: Any) -> str:
        return ", ".join(show_value(v) for v in vs)
    k = ev[0]
    if k in ("send", "recv"):
        arrow = "->" if k == "send" else "<-"
        return f"{k} {show_value(ev[1])}<{vals(ev[2])}> {arrow} V{ev[3]}"
    if k == "bcast":
        return f"bcast b<{vals(ev[1])}>"
    if k == "brecv":
        return f"brecv b<{vals(ev[1])}> from V{ev[2]}"
    if k in ("command", "query", "service"):
        return f"{k} {ev[1]}<{vals(ev[2])}>"
    if k in ("answer", "fresh"):
        return f"{k} ({vals(ev[1])})"
    if len(ev) > 1:
        return f"{k} {ev[1]}"
    return k


@dataclass
class PeriodReplay:
    """What the generated controllers did, period by period."""

    periods: int                                    # periods replayed
    events: list[tuple[int, int, tuple[Any, ...]]]  # (period, vehicle, event), in order
    expected: int                                   # events the counterexample has
    divergence: str = ""                            # the first difference, in words
    threads: dict[int, list[str]] = field(default_factory=dict)

    @property
    def same(self) -> bool:
        return not self.divergence


def transition_places(table: ProgramTable) -> dict[int, tuple[str, str, int]]:
    """id(transition) -> (automaton, mode, index in the mode's transitions)."""
    return {id(tr): (an, mn, k) for an, at in table.automata.items()
            for mn, mt in at.modes.items() for k, tr in enumerate(mt.transitions)}


def _longest_timeout(table: ProgramTable) -> float:
    from picc.runtime.ir import After
    return max((st.op.seconds for bt in table.behaviors.values() for st in bt.states
                if isinstance(st.op, After)), default=0.0)


def replay_periodic(table: ProgramTable, instance: Instance, labels: list[Label]
                    ) -> PeriodReplay:
    """Step the engine's vehicles through the periods ``labels`` (a periodic
    counterexample, first periods included) and compare, period by period,
    the π events and the automaton's mode with the counterexample's."""
    prog = controlled(table)
    where = transition_places(table)
    addrs = [v.addr for v in instance.vehicles]
    bus = _PeriodBus(addrs)
    queries = {a: _Queries() for a in addrs}
    oracles = {a: _Oracle() for a in addrs}
    vehicles = {v.addr: Vehicle(prog, v.addr, v.role, bus.endpoints[v.addr],  # type: ignore[arg-type]
                                leader=Vid(v.leader) if v.leader is not None else None,
                                lowlevel=queries[v.addr])
                for v in instance.vehicles}
    clock = {a: 0.0 for a in addrs}
    long_wait = _longest_timeout(table) + LONG_WAIT_PAD_S
    inbox: dict[int, list[tuple[Any, ...]]] = {a: [] for a in addrs}   # broadcasts on the way
    requests: dict[int, list[tuple[int, str, tuple[Any, ...]]]] = {a: [] for a in addrs}
    events: list[tuple[int, int, tuple[Any, ...]]] = []
    expected_total = 0
    first_bcasts: list[tuple[int, tuple[Any, ...]]] = []
    for n, lab in enumerate(labels, 1):
        if not (isinstance(lab, tuple) and lab and lab[0] == "period"):
            raise ValueError(f"step {n} is not a period: not a periodic counterexample")
        _, a, wait, answer, subs, mode = lab
        if a not in vehicles:
            raise ValueError(f"period {n}: no vehicle {a} in the instance")
        if wait is not None and bus.starting is not None:
            bus.started()
            for d, ev in first_bcasts:
                inbox[d].append(ev)
        want = inbox[a]
        inbox[a] = []
        for sub in subs:
            want.extend(_expected(sub, a))
            if sub[0] == "bcast" and sub[5]:
                for d in sub[5]:
                    ev = ("brecv", tuple(sub[4]), a)
                    if wait is None:
                        first_bcasts.append((d, ev))
                    else:
                        inbox[d].append(ev)
            elif sub[0] == "send" and sub[2] == a and sub[1] != a:
                bus.release(sub[1], a, sub[5], tuple(sub[6]))
            elif sub[0] == "guard":
                oracles[a].open.add((sub[2], sub[3], sub[4].line))
            elif sub[0] == "sigout" and sub[5] is not None and sub[5].guard is not None:
                an, mn, _ = where[id(sub[5])]
                oracles[a].open.add((an, mn, sub[5].line))
            elif sub[0] == "query" and sub[4] not in ("get_id", "get_ldr"):
                queries[a].answers.append((sub[4], tuple(sub[5])))
        # brecv events come first (take-in), the period's own in its order
        want.sort(key=lambda ev: ev[0] != "brecv")
        expected_total += len(want)
        if answer is not None:
            k = next((i for i, (_, name, args) in enumerate(requests[a])
                      if name == answer[2] and args == tuple(answer[3])), None)
            if k is None:
                return PeriodReplay(n - 1, events, expected_total,
                                    f"period {n}, vehicle {a}: no pending request "
                                    f"{answer[2]}<...> to answer", _threads(vehicles))
            vehicles[a].answer(requests[a].pop(k)[0], answer[4])
        clock[a] += long_wait if wait else SHORT_PERIOD_S     # (None: a first period)
        out = vehicles[a].step(clock[a], oracles[a])
        oracles[a].open.clear()
        requests[a].extend((r.token, r.name, tuple(r.args)) for r in out.requests)
        got = [ev for ev in map(_engine_event, out.events) if ev is not None]
        events.extend((n, a, ev) for ev in got)
        if got != want:
            k = next((i for i, (x, y) in enumerate(zip(got, want)) if x != y),
                     min(len(got), len(want)))
            g = show_event(got[k]) if k < len(got) else "nothing more"
            w = show_event(want[k]) if k < len(want) else "nothing more"
            return PeriodReplay(n, events, expected_total,
                                f"period {n}, vehicle {a}: event {k + 1} of the period is "
                                f"`{g}`, the counterexample has `{w}`", _threads(vehicles))
        v = vehicles[a]
        if (v.automaton, v.mode) != (mode[0] or "", mode[1] or ""):
            return PeriodReplay(n, events, expected_total,
                                f"period {n}, vehicle {a}: the automaton is in "
                                f"{v.automaton}.{v.mode}, the counterexample has "
                                f"{mode[0]}.{mode[1]}", _threads(vehicles))
    return PeriodReplay(len(labels), events, expected_total, "", _threads(vehicles))


def _threads(vehicles: dict[int, Vehicle]) -> dict[int, list[str]]:
    return {a: [f"{t.behavior}.{t.state.name}" for t in v.threads] for a, v in vehicles.items()}
