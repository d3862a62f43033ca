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

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from picc.runtime.ir import Bcast, Select, Send
from picc.runtime.trace import Event
from picc.runtime.values import Chan, Vid, show
from picc.verify.model import STATEFUL_COMMANDS, Model
from picc.verify.state import PEERS, THREADS, GState
from picc.verify.step import LOST, Label, Semantics, _chans, _set_peers, _val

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


# ------------------------------------------------------------ picc conform
#
# A log is checked online and per vehicle.  Vehicles meet only in the
# messages the log shows (a point-to-point message taken, a broadcast sent):
# each vehicle's own steps (its threads' local work, the synchronisations of
# its own threads, its automaton, its service answers) touch nobody else.  So
# the set of global states the log may have led to is the product of one set
# per vehicle, and each message moves the sets of the vehicles it concerns: the
# sender's (an output or broadcast that matches), the receiver's (an input
# that takes it), every other vehicle's on the bus for a broadcast (each ready
# listener takes it, as in the model).  The work per message is that of one
# or two vehicles, whatever the size of the fleet; buses (CAN groups) are
# independent and checked one by one.

@dataclass
class BusMessage:
    """One π-level message of a log: ``kind`` send (taken) or bcast."""

    index: int                     # 1-based, in the bus's order
    time: float
    kind: str
    src: int
    dst: int | None
    text: str                      # ``c2.1<V1>`` (send) or ``<V3, c3.1>`` (bcast)
    bus: str = ""

    def describe(self) -> str:
        if self.kind == "bcast":
            return f"vehicle {self.src} broadcasts {self.text}"
        return f"vehicle {self.src} sends {self.text} to vehicle {self.dst}"


@dataclass
class Divergence:
    """Where the log leaves the model: the message, the vehicle whose model
    cannot make its part of it, and where that vehicle's threads may be."""

    message: BusMessage
    vehicle: int
    role: str
    reason: str
    waiting: list[str]             # the vehicle's threads, in spec terms
    expected: list[str]            # what the vehicle could put on the bus instead


class ConformError(ValueError):
    """The log cannot be checked (a value that does not parse, an unknown vehicle)."""


_VALUE = re.compile(r"c(\d+)\.(\d+)|V(\d+)|True|False|-")


def parse_values(text: str) -> tuple[Any, ...]:
    """``V1, True, c2.3`` (as :func:`picc.runtime.values.show` writes them) to values."""
    out: list[Any] = []
    for part in (p.strip() for p in text.split(",")) if text.strip() else ():
        m = _VALUE.fullmatch(part)
        if m is None:
            raise ConformError(f"`{part}` is not a value (c<owner>.<serial>, V<addr>, True, False)")
        if m.group(1) is not None:
            out.append(Chan(int(m.group(1)), int(m.group(2))))
        elif m.group(3) is not None:
            out.append(Vid(int(m.group(3))))
        else:
            out.append({"True": True, "False": False, "-": None}[part])
    return tuple(out)


def parse_message_text(kind: str, text: str) -> tuple[Chan | None, tuple[Any, ...]]:
    """(channel, values) of a message's text."""
    if kind == "bcast":
        if not (text.startswith("<") and text.endswith(">")):
            raise ConformError(f"`{text}` is not a broadcast's values")
        return None, parse_values(text[1:-1])
    head, lt, rest = text.partition("<")
    chan = parse_values(head)
    if len(chan) != 1 or type(chan[0]) is not Chan or (lt and not rest.endswith(">")):
        raise ConformError(f"`{text}` is not a message on a channel")
    return chan[0], parse_values(rest[:-1]) if lt else ()


def bus_messages_by_bus(frames: Iterable[Any]) -> dict[str, list[BusMessage]]:
    """The π-level messages of a log's frames, per bus (the frame's channel), in order."""
    from picc.can.logs import pi_events
    by_bus: dict[str, list[Any]] = {}
    for f in frames:
        by_bus.setdefault(str(f.channel or ""), []).append(f)
    out: dict[str, list[BusMessage]] = {}
    for bus, fs in by_bus.items():
        evs = pi_events(fs)
        msgs: list[BusMessage] = []
        offers: dict[tuple[int, int | None, str], str] = {}
        for e in evs:
            if e.kind == "offer":
                idx, _, text = e.label.partition(" ")
                offers[(e.src, e.dst, idx)] = text
        for e in sorted(evs, key=lambda e: e.time):
            if e.kind == "bcast":
                msgs.append(BusMessage(len(msgs) + 1, e.time, "bcast", e.src, None, e.label, bus))
            elif e.kind == "taken" and e.dst is not None:
                # a taken offer: the offer went from ``e.dst`` to ``e.src``
                got = offers.get((e.dst, e.src, e.label))
                if got is not None:
                    msgs.append(BusMessage(len(msgs) + 1, e.time, "send", e.dst, e.src, got, bus))
        if msgs:
            out[bus] = msgs
    return out


def _replace(veh: Any, **fields: Any) -> Any:
    return Semantics._replace(veh, **fields)


def _on_bus(lab: Label) -> bool:
    return lab[0] in ("bcast", "lost", "crash") or (lab[0] in ("send", "race") and lab[1] != lab[2])


class VehicleTracker:
    """The states each vehicle of one bus may be in after the messages so far."""

    def __init__(self, sem: Semantics, limit: int = 20_000) -> None:
        self.sem = sem
        self.m = sem.m
        self.base = sem.initial()
        self.n = len(self.base)
        self.frontier: list[dict[Any, None]] = [{v: None} for v in self.base]
        self.limit = limit
        self._succ: dict[tuple[int, Any, bool], tuple[Any, ...]] = {}
        self._finite_local = self._finite_local_work()
        self._closed: list[list[Any] | None] = [None] * self.n
        self.peak = 1                # the largest set of states one vehicle had
        self.exceeded = False

    def _state(self, a: int, veh: Any) -> GState:
        b = self.base
        return b[:a] + (veh,) + b[a + 1:]

    def _successors(self, a: int, veh: Any, full: bool) -> tuple[Any, ...]:
        """Vehicle ``a``'s states one own step after ``veh``: by the first
        thread's local step alone where there is one (unless ``full``), else
        by every step that is not on the bus.  Remembered per state."""
        key = (a, veh, full)
        hit = self._succ.get(key)
        if hit is None:
            state = self._state(a, veh)
            local = None if full else self._local_step(state, a, veh)
            steps: Iterable[tuple[Label, GState]]
            if local is None:
                full = True
                steps = self.sem.vehicle_steps(state, a)
            else:
                steps = local
            hit = tuple(dict.fromkeys(s2[a] for lab, s2 in steps if not _on_bus(lab)))
            if len(self._succ) > 1 << 17:
                self._succ.clear()
            self._succ[key] = hit
            if full:
                self._succ[(a, veh, True)] = hit
        return hit

    def _finite_local_work(self) -> dict[str, list[bool]]:
        """Per state: a thread there is at a local-only operation and every run
        of local-only operations from it ends (no loop of them): taking its
        local work first then never puts the other threads off for ever."""
        sem, m = self.sem, self.m
        nodes = {(b, i) for b, ls in sem.local_at.items() for i, ok in enumerate(ls) if ok}
        succ = {n: [x for x in m._succ_global(*n) if x in nodes] for n in nodes}
        finite: set[tuple[str, int]] = set()
        changed = True
        while changed:
            changed = False
            for n in nodes - finite:
                if all(x in finite for x in succ[n]):
                    finite.add(n)
                    changed = True
        return {b: [(b, i) in finite for i in range(len(ls))] for b, ls in sem.local_at.items()}

    def _local_step(self, state: GState, a: int, veh: Any) -> list[tuple[Label, GState]] | None:
        """The step of the first thread at an operation that touches only
        itself and leaves what broadcasts the vehicle listens to as it is:
        such steps commute with every other step and with every message, so
        the threads' local work need not be interleaved (the explorer's
        reduction, :mod:`picc.verify.explore`); None if there is none."""
        sem = self.sem
        brecv = sem.brecv_at
        for i, t in enumerate(veh[THREADS]):
            if not self._finite_local[t[0]][t[1]] or sem.frozen_at[t[0]][t[1]]:
                continue
            steps = list(sem.thread_steps(state, a, i, t))
            ready = sum(brecv[u[0]][u[1]] for u in veh[THREADS])
            if steps and all(sum(brecv[u[0]][u[1]] for u in s2[a][THREADS]) == ready
                             for _, s2 in steps):
                return steps
        return None

    def closure(self, a: int) -> list[Any]:
        """Vehicle ``a``'s states after any of its own steps (position ``a``)."""
        hit = self._closed[a]
        if hit is not None:
            return hit
        seen: dict[Any, None] = dict.fromkeys(self.frontier[a])
        todo = list(seen)
        while todo:
            if len(seen) > self.limit:
                self.exceeded = True
                break
            v = todo.pop()
            for w in self._successors(a, v, False):
                if w not in seen:
                    seen[w] = None
                    todo.append(w)
        out = self._closed[a] = list(seen)
        self.peak = max(self.peak, len(out))
        return out

    def _move(self, a: int, states: Iterable[Any]) -> None:
        self.frontier[a] = dict.fromkeys(states)
        self._closed[a] = None

    # ------------------------------------------------------------ one message
    def outputs(self, a: int, veh: Any, chan: Chan, values: tuple[Any, ...], dst: int
                ) -> list[Any]:
        """Vehicle ``a``'s states after its thread gave ``values`` on ``chan`` to
        vehicle ``dst`` (an output, or a choice's output branch, or the offer of
        a choice that committed another branch as the receiver took it)."""
        sem = self.sem
        if dict(veh[PEERS]).get(chan) != dst:
            return []
        out = []
        peers = _set_peers(veh[PEERS], _chans(values), dst)
        threads = veh[THREADS]
        for i, t in enumerate(threads):
            beh, st, frame = t
            op = sem.ops[beh][st]
            branches = [op] if isinstance(op, Send) else (
                [sem.ops[beh][b] for b in op.branches] if isinstance(op, Select) else [])
            for bop in branches:
                if not isinstance(bop, Send) or (frame and frame[-1] is LOST):
                    continue
                if _val(frame, bop.chan) != chan or tuple(
                        _val(frame, o) for o in bop.args) != values:
                    continue
                new = list(threads)
                new[i] = sem.thread(beh, bop.next, frame)
                out.append(_replace(veh, threads=tuple(new), peers=peers))
                if isinstance(op, Select):
                    # the race: another branch committed, the offer was taken anyway
                    for lab, s2 in sem.thread_steps(self._state(a, veh), a, i, t):
                        if lab[0] not in ("send", "race") and not _on_bus(lab):
                            out.append(_replace(s2[a], peers=_set_peers(
                                s2[a][PEERS], _chans(values), dst)))
        return out

    def inputs(self, d: int, veh: Any, chan: Chan | None, values: tuple[Any, ...], src: int
               ) -> list[Any]:
        """Vehicle ``d``'s states after one of its inputs took the message (on
        ``chan``; None: a broadcast, which every ready listener takes)."""
        sem = self.sem
        threads = veh[THREADS]
        chans = _chans(values)
        if chan is None:
            new = list(threads)
            hit = False
            for j, u in enumerate(threads):
                for kind, _, binds, spawn, c in sem.inputs(u):
                    if kind == "brecv" and sem.fit(c, values):
                        sem._receive(new, j, spawn, c, binds, values)
                        hit = True
                        break
            if not hit:
                return [veh]
            return [_replace(veh, threads=tuple(new), peers=_set_peers(veh[PEERS], chans, src))]
        out = []
        for j, u in enumerate(threads):
            for kind, key, binds, spawn, c in sem.inputs(u):
                if kind == "recv" and key == chan and sem.fit(c, values):
                    new = list(threads)
                    sem._receive(new, j, spawn, c, binds, values)
                    out.append(_replace(veh, threads=tuple(new),
                                        peers=_set_peers(veh[PEERS], [chan, *chans], src)))
        return out

    def broadcasts(self, veh: Any, values: tuple[Any, ...]) -> list[Any]:
        sem = self.sem
        out = []
        for i, (beh, st, frame) in enumerate(veh[THREADS]):
            op = sem.ops[beh][st]
            if isinstance(op, Bcast) and tuple(_val(frame, o) for o in op.args) == values:
                new = list(veh[THREADS])
                new[i] = sem.thread(beh, op.next, frame)
                out.append(_replace(veh, threads=tuple(new)))
        return out

    def step(self, msg: BusMessage) -> Divergence | None:
        """Move the vehicles ``msg`` concerns; the divergence if one cannot."""
        chan, values = parse_message_text(msg.kind, msg.text)
        for who in (msg.src, msg.dst):
            if who is not None and not 1 <= who <= self.n:
                raise ConformError(f"message {msg.index} ({msg.describe()}): vehicle {who} "
                                   f"is not one of the scenario's {self.n} on this bus")
        a = msg.src - 1
        before = self.closure(a)
        if msg.kind == "bcast":
            sent = [w for v in before for w in self.broadcasts(v, values)]
        else:
            assert chan is not None and msg.dst is not None
            sent = [w for v in before for w in self.outputs(a, v, chan, values, msg.dst)]
        if not sent:
            return self._diverged(msg, a, before, "its model has no output of this message here")
        if msg.kind == "send":
            assert msg.dst is not None
            d = msg.dst - 1
            got_before = self.closure(d)
            got = [w for v in got_before for w in self.inputs(d, v, chan, values, msg.src)]
            if not got:
                return self._diverged(msg, d, got_before,
                                      "no input of its model takes this message here")
            self._move(d, got)
        else:
            for d in range(self.n):
                if d != a:
                    before_d = self.closure(d)
                    after = [w for v in before_d for w in self.inputs(d, v, None, values, msg.src)]
                    if after != before_d:        # (no listener ready: nothing moved)
                        self._move(d, after)
        self._move(a, sent)
        return None

    # ------------------------------------------------------------ reporting
    def _diverged(self, msg: BusMessage, a: int, states: list[Any], reason: str) -> Divergence:
        waiting: dict[str, None] = {}
        expected: dict[str, None] = {}
        for v in states[:200]:
            for beh, st, frame in v[THREADS]:
                if self.sem.frozen_at[beh][st]:
                    continue
                d, name, line = self.m.state_label(beh, st)
                waiting[f"{beh}.{d} at {name} (line {line})"] = None
            for e in self._bus_offers(v):
                expected[e] = None
        return Divergence(msg, a + 1, self.base[a][0], reason, list(waiting)[:8],
                          list(expected)[:8])

    def _bus_offers(self, veh: Any) -> list[str]:
        """What a vehicle in state ``veh`` may put on the bus next, as a log shows it."""
        out = []
        for beh, st, frame in veh[THREADS]:
            op = self.sem.ops[beh][st]
            ops = [op] + ([self.sem.ops[beh][b] for b in op.branches]
                          if isinstance(op, Select) else [])
            for o in ops:
                if isinstance(o, Send):
                    chan = _val(frame, o.chan)
                    peer = dict(veh[PEERS]).get(chan) if type(chan) is Chan else None
                    if peer is not None:
                        vals = ", ".join(show(_val(frame, x)) for x in o.args)
                        text = f"{show(chan)}<{vals}>" if o.args else show(chan)
                        out.append(f"send {text} to vehicle {peer}")
                elif isinstance(o, Bcast):
                    vals = ", ".join(show(_val(frame, x)) for x in o.args)
                    out.append(f"broadcast <{vals}>")
        return out


@dataclass
class ConformReport:
    buses: int
    vehicles: int
    messages: int
    checked: int                       # messages checked before a divergence (or all)
    divergence: Divergence | None
    complete: bool                     # False: a vehicle's set of states hit the bound
    peak: int                          # the largest set of states one vehicle had
    seconds: float

    @property
    def conforms(self) -> bool | None:
        if self.divergence is not None:
            return False
        return True if self.complete else None

    def to_json(self) -> dict[str, Any]:
        d = self.divergence
        return {
            "conforms": self.conforms, "buses": self.buses, "vehicles": self.vehicles,
            "messages": self.messages, "checked": self.checked, "complete": self.complete,
            "peak_states_per_vehicle": self.peak, "seconds": round(self.seconds, 3),
            "divergence": None if d is None else {
                "message": d.message.index, "bus": d.message.bus, "time": d.message.time,
                "kind": d.message.kind, "src": d.message.src, "dst": d.message.dst,
                "text": d.message.text, "vehicle": d.vehicle, "role": d.role,
                "reason": d.reason, "waiting": d.waiting, "expected": d.expected},
        }


def check_buses(model: Model, instances: dict[str, Any], messages: dict[str, list[BusMessage]],
                *, limit: int = 20_000, progress: Any = None) -> ConformReport:
    """Check every bus's messages against its vehicles (``instances``: bus ->
    :class:`~picc.verify.instance.Instance`); the first divergence in log order
    of its bus (buses in name order) stops the check."""
    import time
    t0 = time.perf_counter()
    total = sum(len(m) for m in messages.values())
    checked = 0
    peak = 1
    complete = True
    for bus in sorted(messages):
        inst = instances.get(bus)
        if inst is None and bus.isdigit():
            inst = instances.get(f"v2v{bus}")        # .asc/.blf number their channels
        if inst is None and len(messages) == len(instances) == 1:
            inst = next(iter(instances.values()))    # one bus, under another name
        if inst is None:
            raise ConformError(f"bus `{bus}` of the log is not one of the scenario's "
                               f"({', '.join(sorted(instances)) or 'none'})")
        tracker = VehicleTracker(semantics_for_traces(model, inst), limit)
        for msg in messages[bus]:
            div = tracker.step(msg)
            if div is not None:
                return ConformReport(len(messages), sum(len(i.vehicles) for i in instances.values()),
                                     total, checked, div, not tracker.exceeded,
                                     max(peak, tracker.peak), time.perf_counter() - t0)
            checked += 1
            if progress is not None:
                progress(checked, total)
        peak = max(peak, tracker.peak)
        complete = complete and not tracker.exceeded
    return ConformReport(len(messages), sum(len(i.vehicles) for i in instances.values()),
                         total, checked, None, complete, peak, time.perf_counter() - t0)
