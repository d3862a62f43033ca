"""One step of the closed system: every transition a global state has.

The rules follow ``docs/semantics.md``:

* a thread's local operations (command, query, service request, signal to the
  automaton, ``tau``, ``new``, ``||``, match, call, end) each make one step;
* ``'c<v>`` synchronises with an input on ``c`` of another thread of the same
  vehicle, or of the vehicle the peer table routes ``c`` to — never a third;
* ``'b<v>`` is delivered atomically to every ready ``r(...)`` input of every
  other vehicle (a replicated ``!r(x)`` is always ready) and never blocks;
* the environment answers service requests (``join_ok`` by the join rule, or
  every answer with ``services="any"``), fires automaton transitions guarded
  only by physics at any time (their guards "may become true"), and takes
  commands at once.

Transitions are ``(label, state)``; a label is a tuple whose first element
names the kind (see :func:`picc.verify.counterexample.describe`).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import product
from typing import Any, Final

from picc.runtime.ir import (
    After,
    BRecv,
    Call,
    Command,
    End,
    Fork,
    Fresh,
    Lit,
    Match,
    Query,
    Recv,
    Replicate,
    Select,
    Send,
    Service,
    SigIn,
    Tau,
)
from picc.runtime.kinds import fits, receive_kinds
from picc.runtime.values import Chan, Vid
from picc.verify.instance import Instance
from picc.verify.model import (
    K_AFTER,
    K_BCAST,
    K_BRECV,
    K_CALL,
    K_COMMAND,
    K_END,
    K_FORK,
    K_FRESH,
    K_MATCH,
    K_QUERY,
    K_RECV,
    K_REPLICATE,
    K_SELECT,
    K_SEND,
    K_SERVICE,
    K_SIGIN,
    K_SIGOUT,
    K_TAU,
    STATEFUL_COMMANDS,
    Model,
    op_kinds,
)
from picc.verify.state import (
    AUTO,
    JOIN,
    LATCH,
    LDR,
    MODE,
    PEERS,
    ROLE,
    SERIAL,
    SERV,
    THREADS,
    VARS,
    GState,
    Vehicle,
)

# imported classes and module containers as Final names: the compiled
# code reads them from C statics, not from the module's dictionary
_ChanT: Final = Chan
_LitT: Final = Lit


# the marker a thread's frame ends with once its offer is lost for good
LOST: Final = "lost"

STARTUP_OPS = (Tau, Fresh, Fork, Match, Call, Command, Query, End)
JOIN_SERVICES = frozenset({"join_ok", "check_join"})
# how a step counts for the terminal-state checks (successors_marked): a step,
# the stuttering of an inert thread (no way on), or a step that did work and
# came back to its state (a periodic schedule's period: it goes on)
STEP = 0
STUTTER = 1
IN_PLACE = 2

Label = tuple[Any, ...]
Thread = tuple[str, int, tuple[Any, ...]]


def _val(frame: tuple[Any, ...], o: Any) -> Any:
    if type(o) is int:
        # a slot (typed: a native comparison and index)
        k: int = o
        return frame[k] if k < len(frame) else None
    if isinstance(o, _LitT):
        return o.value
    return frame[o] if o < len(frame) else None


def _chans(values: tuple[Any, ...]) -> list[Chan]:
    return [v for v in values if isinstance(v, Chan)]


def _with1(veh: Vehicle, k: int, x: Any) -> Vehicle:
    """``veh`` with field ``k`` set to ``x`` (no keyword arguments to make)."""
    v = list(veh)
    v[k] = x
    return tuple(v)


def _with2(veh: Vehicle, k: int, x: Any, k2: int, x2: Any) -> Vehicle:
    """``veh`` with fields ``k`` and ``k2`` set to ``x`` and ``x2``."""
    v = list(veh)
    v[k] = x
    v[k2] = x2
    return tuple(v)


def _set_peers(peers: tuple[tuple[Chan, int], ...], chans: list[Chan], addr: int
               ) -> tuple[tuple[Chan, int], ...]:
    if not chans:
        return peers
    d = dict(peers)
    for c in chans:
        d[c] = addr
    return tuple(d.items())


class Semantics:
    """Successors of global states for one program and instance."""

    def __init__(self, model: Model, instance: Instance, *, services: str = "rule",
                 freeze_inert: bool = False, startup: bool = True,
                 faults: frozenset[str] = frozenset()) -> None:
        self.m = model
        model.assume_never(instance.never)
        self.faults = faults
        self.loss = "loss" in faults
        self.crash = "crash" in faults
        self.kinds = {(b, self.m.behaviors[b].states[i].op.next): k  # type: ignore[union-attr]
                      for (b, i), k in receive_kinds(model.table).items()}
        self.rejected = 0           # messages an input refused (kinds), over the exploration
        self.inst = instance
        self.services = services
        self.freeze_inert = freeze_inert
        self.startup = startup
        self.n = len(instance.vehicles)
        # per behavior and state, computed once: the operation, whether a thread
        # there is frozen, takes a step touching only itself, and how many
        # broadcast inputs it is ready on
        self.ops, self.op_kind = op_kinds(model.behaviors)
        # an inert thread inside a timed replication's body is not frozen: it
        # may still end, and until it does the replication starts no copy
        timed = self._timed_bodies()
        # (inert_at: where a thread is inert, whether frozen or not; its steps
        # are the stuttering a terminal state may still have, see stutters)
        self.inert_at = {b: [model.info[b].inert[i] and not isinstance(op, End)
                             and (b, i) not in timed
                             for i, op in enumerate(ops)] for b, ops in self.ops.items()}
        self.frozen_at = {b: [freeze_inert and x for x in xs] for b, xs in self.inert_at.items()}
        self.local_at = {b: [self._local_op(b, op) for op in ops] for b, ops in self.ops.items()}
        self.brecv_at = {b: [self._brecv_count(b, op) for op in ops]
                         for b, ops in self.ops.items()}
        self._inputs: dict[Thread, list[tuple[str, Any, tuple[int, ...], bool, Thread]]] = {}

    def _timed_bodies(self) -> set[tuple[str, int]]:
        """The states inside the body of some timed replication ``!after(t) . P``."""
        out: set[tuple[str, int]] = set()
        for b, ops in self.ops.items():
            for op in ops:
                if not isinstance(op, Replicate):
                    continue
                gbeh = op.target[0] if op.target is not None else b
                gop = self.m.behaviors[gbeh].states[op.guard].op
                if isinstance(gop, After):
                    out.update((gbeh, j) for j in self.m.reach_within(gbeh, gop.next))
        return out

    # ------------------------------------------------------------ initial
    def initial(self) -> GState:
        vehicles = []
        for v in self.inst.vehicles:
            bt = self.m.behaviors.get(v.role)
            if bt is None:
                raise KeyError(v.role)
            ldr = Vid(v.leader) if v.leader is not None else None
            auto = self.m.table.roles.get(v.role)
            mode, vars_ = self._auto_start(auto, (), ldr)
            entry = bt.entry
            frame = tuple([None] * len(entry.slots))
            veh: Vehicle = (v.role, auto, mode, vars_, ldr, (), (),
                            ((v.role, entry.entry, frame),), (), v.join, 0)
            vehicles.append(veh)
        state = tuple(vehicles)
        if self.startup:
            state = self._start_up(state)
        return state

    def _start_up(self, state: GState) -> GState:
        """All vehicles start together: each runs its threads' local steps (the
        first control period's work before any frame is on the bus) until every
        thread waits on a communication or is inert.  The steps taken are kept
        in :attr:`startup_labels` (a replay needs them)."""
        self.startup_labels: list[Label] = []
        for a in range(self.n):
            for _ in range(10_000):
                veh = state[a]
                moved = False
                for i, t in enumerate(veh[THREADS]):
                    op = self.m.behaviors[t[0]].states[t[1]].op
                    if self.m.info[t[0]].inert[t[1]] and not isinstance(op, End):
                        continue
                    if not isinstance(op, STARTUP_OPS) or (
                            isinstance(op, Query) and op.name not in ("get_id", "get_ldr")):
                        continue
                    steps = list(self.thread_steps(state, a, i, t))
                    if len(steps) != 1:
                        continue
                    state = steps[0][1]
                    self.startup_labels.append(steps[0][0])
                    moved = True
                    break
                if not moved:
                    break
        return state

    def _auto_start(self, auto: str | None, carried: tuple[tuple[str, Any], ...], ldr: Any
                    ) -> tuple[str | None, tuple[tuple[str, Any], ...]]:
        if auto is None or auto not in self.m.table.automata:
            return None, ()
        at = self.m.table.automata[auto]
        old = dict(carried)
        vals = {name: old.get(name) for name in at.variables}
        for var, src in at.initial_resets:
            vals[var] = self._source(src, vals, ldr)
        return at.initial, tuple((n, vals[n]) for n in at.variables)

    @staticmethod
    def _source(src: str, vals: dict[str, Any], ldr: Any) -> Any:
        if src in vals:
            return vals[src]
        if src == "ldr":
            return ldr
        return None

    # ------------------------------------------------------------ helpers
    def thread(self, beh: str, st: int, frame: tuple[Any, ...]) -> Thread:
        return (beh, st, self.m.normalise(beh, st, frame))

    def enter(self, beh: str, dname: str, args: tuple[Any, ...]) -> Thread:
        d = self.m.behaviors[beh].definitions[dname]
        frame = list(args[: len(d.slots)]) + [None] * (len(d.slots) - len(args))
        return self.thread(beh, d.entry, tuple(frame))

    @staticmethod
    def _bind(frame: tuple[Any, ...], binds: tuple[int, ...], values: tuple[Any, ...]
              ) -> tuple[Any, ...]:
        f = list(frame)
        for i, slot in enumerate(binds):
            if slot < len(f):
                f[slot] = values[i] if i < len(values) else None
        return tuple(f)

    def inputs(self, t: Thread) -> list[tuple[str, Any, tuple[int, ...], bool, Thread]]:
        """The inputs thread ``t`` is ready on: (kind, key, binds, spawn, continuation).

        ``kind`` is recv (key: the channel), brecv or sig (key: the signal);
        with ``spawn`` the thread stays and the continuation is a new thread.
        The continuation's frame is filled by :meth:`_bind` later.  (Remembered
        per thread; the list is not to be changed.)
        """
        out = self._inputs.get(t)
        if out is None:
            if len(self._inputs) > 1 << 16:
                self._inputs.clear()
            out = self._inputs[t] = self._inputs_of(t)
        return out

    def _brecv_count(self, beh: str, op: Any) -> int:
        if isinstance(op, Replicate):
            gbeh = op.target[0] if op.target is not None else beh
            return int(isinstance(self.m.behaviors[gbeh].states[op.guard].op, BRecv))
        if isinstance(op, Select):
            return sum(1 for b in op.branches
                       if isinstance(self.m.behaviors[beh].states[b].op, BRecv))
        return int(isinstance(op, BRecv))

    def _inputs_of(self, t: Thread) -> list[tuple[str, Any, tuple[int, ...], bool, Thread]]:
        beh, st, frame = t
        op = self.m.behaviors[beh].states[st].op
        out: list[tuple[str, Any, tuple[int, ...], bool, Thread]] = []
        if isinstance(op, Replicate):
            gbeh, gframe = self._guard_frame(beh, frame, op)
            gop = self.m.behaviors[gbeh].states[op.guard].op
            self._input_of(gop, gbeh, gframe, True, out)
        elif isinstance(op, Select):
            for b in op.branches:
                self._input_of(self.m.behaviors[beh].states[b].op, beh, frame, False, out)
        else:
            self._input_of(op, beh, frame, False, out)
        return out

    def _guard_frame(self, beh: str, frame: tuple[Any, ...], op: Replicate
                     ) -> tuple[str, tuple[Any, ...]]:
        """The behavior and frame a replication's guard runs in (its own, or
        a new frame of the called definition)."""
        if op.target is None:
            return beh, frame
        gbeh, gdef = op.target
        d = self.m.behaviors[gbeh].definitions[gdef]
        args = tuple(_val(frame, a) for a in op.args)
        return gbeh, tuple(list(args[: len(d.slots)]) + [None] * (len(d.slots) - len(args)))

    @staticmethod
    def _input_of(op: Any, beh: str, frame: tuple[Any, ...], spawn: bool,
                  out: list[tuple[str, Any, tuple[int, ...], bool, Thread]]) -> None:
        if isinstance(op, Recv):
            out.append(("recv", _val(frame, op.chan), op.binds, spawn, (beh, op.next, frame)))
        elif isinstance(op, BRecv):
            out.append(("brecv", None, op.binds, spawn, (beh, op.next, frame)))
        elif isinstance(op, SigIn):
            out.append(("sig", op.name, (), spawn, (beh, op.next, frame)))

    def _deliver_bcast(self, s2: list[Any], a: int, values: tuple[Any, ...]) -> list[int]:
        """``values`` broadcast by vehicle ``a`` taken, in ``s2``, by the first
        fitting input ready on ``r`` of each thread of every other vehicle;
        returns the vehicles (addresses) that took it."""
        got: list[int] = []
        chans = _chans(values)
        for d in range(self.n):
            if d == a:
                continue
            dv = s2[d]
            dnew = list(dv[THREADS])
            hit = False
            for j, u in enumerate(dv[THREADS]):
                for kind, _, binds, spawn, c in self.inputs(u):
                    if kind == "brecv" and self.fit(c, values):
                        self._receive(dnew, j, spawn, c, binds, values)
                        hit = True
                        break
            if hit:
                got.append(d + 1)
                s2[d] = _with2(dv, THREADS, tuple(dnew), PEERS, _set_peers(dv[PEERS], chans, a + 1))
        return got

    def _receive(self, threads: list[Thread], idx: int, spawn: bool, cont: Thread,
                 binds: tuple[int, ...], values: tuple[Any, ...]) -> None:
        """Deliver ``values`` to input ``idx`` of ``threads`` (in place)."""
        beh, st, frame = cont
        new = self.thread(beh, st, self._bind(frame, binds, values))
        if spawn:
            threads.append(new)
        else:
            threads[idx] = new

    # ------------------------------------------------------------ successors
    def successors(self, state: GState) -> Iterator[tuple[Label, GState]]:
        for a in range(self.n):
            yield from self.vehicle_steps(state, a)

    @staticmethod
    def dropped_signal(lab: Label) -> str | None:
        """The signal step ``lab`` sent to the automaton that no transition
        took (it is dropped), or None."""
        return lab[4] if lab[0] == "sigout" and lab[5] is None else None

    def startup_dropped(self) -> str | None:
        """A signal dropped on the way to the initial state (none here: the
        start-up's local steps send no signal)."""
        return None

    def vehicle_steps(self, state: GState, a: int) -> Iterator[tuple[Label, GState]]:
        veh = state[a]
        for i, t in enumerate(veh[THREADS]):
            if self.frozen(t):
                continue
            yield from self.thread_steps(state, a, i, t)
        yield from self.env_steps(state, a)
        if self.crash:
            yield from self.crash_steps(state, a)

    def frozen(self, t: Thread) -> bool:
        """Inert threads take no steps when ``freeze_inert`` (a partial-order
        reduction); a thread about to end still ends."""
        return self.frozen_at[t[0]][t[1]]

    def successors_marked(self, state: GState) -> Iterator[tuple[Label, GState, int]]:
        """:meth:`successors`, each with how it counts: STUTTER for a step of
        an inert thread (one the reduced search freezes), else STEP.  A state
        whose other steps are self-loops and crashes is terminal
        (docs/verifier.md, Properties); the explorer asks this without the
        reduction (``--no-por``), so that both searches call the same states
        terminal."""
        inert = self.inert_at
        for a in range(self.n):
            for i, t in enumerate(state[a][THREADS]):
                if self.frozen(t):
                    continue
                mark = STUTTER if inert[t[0]][t[1]] else STEP
                for lab, s2 in self.thread_steps(state, a, i, t):
                    yield lab, s2, mark
            for lab, s2 in self.env_steps(state, a):
                yield lab, s2, STEP
            if self.crash:
                for lab, s2 in self.crash_steps(state, a):
                    yield lab, s2, STEP

    def local_only(self, state: GState, a: int, i: int) -> bool:
        """Whether thread ``i`` of vehicle ``a`` is at an operation that touches
        nothing but its own thread (independent of every other step, invisible)."""
        t = state[a][THREADS][i]
        return self.local_at[t[0]][t[1]]

    @staticmethod
    def _local_op(beh: str, op: Any) -> bool:
        if isinstance(op, (Tau, Fresh, Fork, End, Service)):
            return True
        if isinstance(op, Command):
            return op.name not in STATEFUL_COMMANDS
        if isinstance(op, Query):
            return op.name == "get_id"
        if isinstance(op, Call):
            return op.target[0] == beh
        return isinstance(op, Match)

    def _with(self, state: GState, a: int, veh: Vehicle) -> GState:
        s2 = list(state)
        s2[a] = veh
        return tuple(s2)

    @staticmethod
    def _done(state: GState, a: int, veh: Vehicle, new: list[Thread],
              fields: dict[str, Any] | None = None) -> GState:
        """``state`` with vehicle ``a`` (``veh``) given the threads ``new`` and
        the ``fields`` (as :meth:`_replace` names them)."""
        v = list(veh)
        v[THREADS] = tuple(new)
        if fields:
            for k, x in fields.items():
                v[_FIELDS[k]] = x
        s2 = list(state)
        s2[a] = tuple(v)
        return tuple(s2)

    @staticmethod
    def _replace(veh: Vehicle, **fields: Any) -> Vehicle:
        v = list(veh)
        for k, x in fields.items():
            v[_FIELDS[k]] = x
        return tuple(v)

    def fit(self, cont: Thread, values: tuple[Any, ...]) -> bool:
        """Whether an input whose continuation is ``cont`` can take ``values``:
        the kinds its uses need (:func:`picc.runtime.kinds.receive_kinds`, as
        the runtime checks them); a message that does not fit is dropped by
        that input (counted in :attr:`rejected`) and it keeps waiting."""
        k = self.kinds.get((cont[0], cont[1]))
        if k is None or fits(k, values):
            return True
        self.rejected += 1
        return False

    def takers(self, state: GState, a: int, i: int, chan: Chan, values: tuple[Any, ...]
               ) -> Iterator[tuple[int, Thread, Thread, GState]]:
        """Every way an input may take ``values`` offered on ``chan`` by thread
        ``i`` of vehicle ``a`` (which is left where it is): another thread of
        the same vehicle, or one of the vehicle the peer table routes ``chan``
        to.  Yields (receiving vehicle, its continuation, the receiving thread,
        the state with it moved and the peer tables updated)."""
        veh = state[a]
        addr = a + 1
        for j, u in enumerate(veh[THREADS]):
            if j == i:
                continue
            for kind, key, binds, spawn, c in self.inputs(u):
                if kind == "recv" and key == chan and self.fit(c, values):
                    new = list(veh[THREADS])
                    self._receive(new, j, spawn, c, binds, values)
                    yield a, c, u, self._with(state, a, _with1(veh, THREADS, tuple(new)))
        peer = dict(veh[PEERS]).get(chan)
        if peer is None or peer == addr or peer > self.n:
            return
        d = peer - 1
        dv = state[d]
        for j, u in enumerate(dv[THREADS]):
            for kind, key, binds, spawn, c in self.inputs(u):
                if kind != "recv" or key != chan or not self.fit(c, values):
                    continue
                dnew = list(dv[THREADS])
                self._receive(dnew, j, spawn, c, binds, values)
                chans = _chans(values)
                s2 = list(state)
                s2[a] = _with1(veh, PEERS, _set_peers(veh[PEERS], chans, peer))
                s2[d] = _with2(dv, THREADS, tuple(dnew),
                               PEERS, _set_peers(dv[PEERS], [chan] + chans, addr))
                yield d, c, u, tuple(s2)

    def _select(self, state: GState, a: int, i: int, t: Thread, op: Select
                ) -> Iterator[tuple[Label, GState]]:
        """A choice: an input branch moves when a partner acts, a signal branch
        when the signal is latched, tau and match branches at once, a timeout
        branch whenever the choice is current (the verifier is untimed), an
        output branch when a receiver is ready.  When a branch other than the
        output commits, a receiver ready for the withdrawn offer may take it in
        the same step (the race the runtime accepts, docs/semantics.md)."""
        beh, st, frame = t
        veh = state[a]
        addr = a + 1
        states = self.m.behaviors[beh].states
        offer: tuple[Chan, tuple[Any, ...]] | None = None
        for b in op.branches:
            bop = states[b].op
            if isinstance(bop, Send):
                chan = _val(frame, bop.chan)
                if isinstance(chan, Chan):
                    offer = (chan, tuple(_val(frame, o) for o in bop.args))
        for kind, key, binds, spawn, c in self.inputs(t):
            if kind == "sig" and key in veh[LATCH]:
                new = list(veh[THREADS])
                self._receive(new, i, spawn, c, binds, ())
                latch = tuple(x for x in veh[LATCH] if x != key)
                s2 = self._with(state, a, self._replace(veh, threads=tuple(new), latch=latch))
                yield from self._with_race(("sigin", addr, beh, st, key), s2, a, i, offer)
        for b in op.branches:
            bop = states[b].op
            if isinstance(bop, (Tau, Match)):
                for lab, s2 in self.thread_steps(state, a, i, (beh, b, frame)):
                    yield from self._with_race(lab, s2, a, i, offer)
            elif isinstance(bop, After):
                new = list(veh[THREADS])
                new[i] = self.thread(beh, bop.next, frame)
                s2 = self._with(state, a, self._replace(veh, threads=tuple(new)))
                yield from self._with_race(("timeout", addr, beh, st, bop.seconds), s2, a, i,
                                           offer)
            elif isinstance(bop, Send):
                for lab, s2 in self.thread_steps(state, a, i, (beh, b, frame)):
                    if lab[0] == "send":
                        yield lab, s2

    def _with_race(self, lab: Label, s2: GState, a: int, i: int,
                   offer: tuple[Chan, tuple[Any, ...]] | None
                   ) -> Iterator[tuple[Label, GState]]:
        """A branch of a choice committed (``lab``, ``s2``); with an output
        branch beside it, also every way a ready receiver took the withdrawn
        offer in the same step."""
        yield lab, s2
        if offer is None:
            return
        chan, values = offer
        for d, c, u, s3 in self.takers(s2, a, i, chan, values):
            yield (("race", a + 1, d + 1, lab, chan, values, c[0], u[1]), s3)

    def _tick(self, state: GState, a: int, i: int, t: Thread, op: Replicate
              ) -> Iterator[tuple[Label, GState]]:
        """A timed replication ``!after(t) . P`` starts a copy of P whenever it
        likes (untimed), but only while no earlier copy is still running: the
        state space stays finite (a bound the runtime does not have; see
        docs/verifier.md, Limits)."""
        beh, st, frame = t
        gbeh, gframe = self._guard_frame(beh, frame, op)
        gop = self.m.behaviors[gbeh].states[op.guard].op
        if not isinstance(gop, After):
            return
        body = self.m.reach_within(gbeh, gop.next)
        veh = state[a]
        if any(u[0] == gbeh and u[1] in body for u in veh[THREADS]):
            return
        new = list(veh[THREADS]) + [self.thread(gbeh, gop.next, gframe)]
        yield (("tick", a + 1, beh, st, gop.seconds),
               self._with(state, a, self._replace(veh, threads=tuple(new))))

    def crash_steps(self, state: GState, a: int) -> Iterator[tuple[Label, GState]]:
        """With ``crash``: the vehicle stops for good (its threads, automaton
        and pending requests are gone; nobody hears from it again)."""
        veh = state[a]
        if veh[THREADS] or veh[AUTO] is not None or veh[SERV] or veh[LATCH]:
            yield (("crash", a + 1), self._with(state, a, self._replace(
                veh, threads=(), auto=None, mode=None, vars=(), serv=(), latch=())))

    def thread_steps(self, state: GState, a: int, i: int, t: Thread
                     ) -> Iterator[tuple[Label, GState]]:
        beh, st, frame = t
        veh = state[a]
        addr = a + 1
        op = self.ops[beh][st]
        opk = self.op_kind[beh][st]      # (op's class: model.op_kinds)
        threads = list(veh[THREADS])

        if opk == K_SEND:
            chan = _val(frame, op.chan)
            values = tuple(_val(frame, o) for o in op.args)
            if not isinstance(chan, _ChanT) or (frame and frame[-1] is LOST):
                return
            cont = self.thread(beh, op.next, frame)
            remote = False
            for d, c, u, took in self.takers(state, a, i, chan, values):
                remote = remote or d != a
                new = list(took[a][THREADS])
                new[i] = cont
                lab = ("send", addr, d + 1, beh, st, chan, values, c[0], u[1])
                yield lab, self._with(took, a, _with1(took[a], THREADS, tuple(new)))
            if self.loss:
                peer = dict(veh[PEERS]).get(chan)
                if remote or (peer is not None and peer != addr):
                    # the offer is lost for good: the thread waits for ever
                    new = list(threads)
                    new[i] = (beh, st, frame + (LOST,))
                    yield (("lost", addr, beh, st, chan, values, peer), self._done(state, a, veh, new))
            return
        if opk == K_AFTER:
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            yield (("after", addr, beh, st, op.seconds), self._done(state, a, veh, new))
            return
        if opk == K_SELECT:
            yield from self._select(state, a, i, t, op)
            return
        if opk == K_REPLICATE:
            yield from self._tick(state, a, i, t, op)
        if opk == K_RECV or opk == K_BRECV or opk == K_SIGIN or opk == K_REPLICATE:
            # inputs move when a partner acts; a signal input moves on its own
            for kind, key, binds, spawn, c in self.inputs(t):
                if kind == "sig" and key in veh[LATCH]:
                    new = list(threads)
                    self._receive(new, i, spawn, c, binds, ())
                    latch = tuple(s for s in veh[LATCH] if s != key)
                    yield (("sigin", addr, beh, st, key), self._done(state, a, veh, new, {"latch": latch}))
            return
        if opk == K_BCAST:
            values = tuple(_val(frame, o) for o in op.args)
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            s2 = list(state)
            s2[a] = _with1(veh, THREADS, tuple(new))
            got = self._deliver_bcast(s2, a, values)
            yield (("bcast", addr, beh, st, values, tuple(got)), tuple(s2))
            if self.loss and got:
                # the broadcast misses some of the vehicles in range
                for keep in product((False, True), repeat=len(got)):
                    if all(keep):
                        continue
                    s3 = list(s2)
                    for d, k in zip(got, keep):
                        if not k:
                            s3[d - 1] = state[d - 1]
                    yield (("bcast", addr, beh, st, values,
                            tuple(d for d, k in zip(got, keep) if k)), tuple(s3))
            return
        if opk == K_COMMAND:
            values = tuple(_val(frame, o) for o in op.args)
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            fields: dict[str, Any] = {}
            if op.name == "set_ldr" and values:
                fields["ldr"] = values[0]
            yield (("cmd", addr, beh, st, op.name, values), self._done(state, a, veh, new, fields))
            return
        if opk == K_QUERY:
            answers: list[tuple[Any, ...]]
            if op.name == "get_id":
                answers = [(Vid(addr),) * max(1, len(op.binds))]
            elif op.name == "get_ldr":
                answers = [(veh[LDR],) * max(1, len(op.binds))]
            else:
                dom = [Vid(k + 1) for k in range(self.n)]
                answers = list(product(dom, repeat=len(op.binds)))
            for vals in answers:
                new = list(threads)
                new[i] = self.thread(beh, op.next, self._bind(frame, op.binds, vals))
                yield (("query", addr, beh, st, op.name, vals), self._done(state, a, veh, new))
            return
        if opk == K_SERVICE:
            reply = _val(frame, op.reply)
            values = tuple(_val(frame, o) for o in op.args)
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            serv = veh[SERV] + ((op.name, reply, values),)
            yield (("service", addr, beh, st, op.name, (reply,) + values), self._done(state, a, veh, new, {"serv": serv}))
            return
        if opk == K_SIGOUT:
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            base = _with1(veh, THREADS, tuple(new))
            unguarded = False
            for tr, nveh in self._fire(base, op.name):
                unguarded = unguarded or (tr.guard is None and not tr.guard_text)
                yield (("sigout", addr, beh, st, op.name, tr), self._with(state, a, nveh))
            if not unguarded:
                yield (("sigout", addr, beh, st, op.name, None), self._with(state, a, base))
            return
        if opk == K_TAU:
            new = list(threads)
            new[i] = self.thread(beh, op.next, frame)
            yield (("tau", addr, beh, st), self._done(state, a, veh, new))
            return
        if opk == K_FRESH:
            f = list(frame)
            serial = veh[SERIAL]
            made = []
            for slot in op.slots:
                serial += 1
                f[slot] = Chan(addr, serial)
                made.append(f[slot])
            new = list(threads)
            new[i] = self.thread(beh, op.next, tuple(f))
            yield (("fresh", addr, beh, st, tuple(made)), self._done(state, a, veh, new, {"serial": serial}))
            return
        if opk == K_FORK:
            new = list(threads)
            new[i] = self.thread(beh, op.branches[0], frame)
            new.extend(self.thread(beh, b, frame) for b in op.branches[1:])
            yield (("fork", addr, beh, st), self._done(state, a, veh, new))
            return
        if opk == K_MATCH:
            subject = _val(frame, op.subject)
            target = op.default
            for pat, nxt in op.arms:
                if _val(frame, pat) == subject and type(_val(frame, pat)) is type(subject):
                    target = nxt
                    break
            new = list(threads)
            if target is None:
                del new[i]
            else:
                new[i] = self.thread(beh, target, frame)
            yield (("match", addr, beh, st, subject, target), self._done(state, a, veh, new))
            return
        if opk == K_CALL:
            tbeh, tdef = op.target
            args = tuple(_val(frame, o) for o in op.args)
            new = list(threads)
            new[i] = self.enter(tbeh, tdef, args)
            if tbeh != beh and tdef == tbeh:
                nveh = self._role_change(_with1(veh, THREADS, tuple(new)), tbeh)
                yield (("role", addr, beh, st, tbeh), self._with(state, a, nveh))
            else:
                yield (("call", addr, beh, st, tdef), self._done(state, a, veh, new))
            return
        if opk == K_END:
            new = list(threads)
            del new[i]
            yield (("end", addr, beh, st), self._done(state, a, veh, new))
            return

    def _role_change(self, veh: Vehicle, role: str) -> Vehicle:
        auto = self.m.table.roles.get(role)
        if auto == veh[AUTO]:
            return self._replace(veh, role=role)
        mode, vars_ = self._auto_start(auto, veh[VARS], veh[LDR])
        return self._replace(veh, role=role, auto=auto, mode=mode, vars=vars_, latch=())

    # ------------------------------------------------------------ automata
    def _apply(self, veh: Vehicle, tr: Any) -> Vehicle:
        vals = dict(veh[VARS])
        for var, src in tr.resets:
            vals[var] = self._source(src, vals, veh[LDR])
        latch = tuple(sorted(set(veh[LATCH]) | set(tr.emits)))
        if tr.become:
            mode, vars_ = self._auto_start(tr.target, tuple(vals.items()), veh[LDR])
            return self._replace(veh, auto=tr.target, mode=mode, vars=vars_, latch=latch)
        return self._replace(veh, mode=tr.target, latch=latch,
                             vars=tuple((n, vals[n]) for n, _ in veh[VARS]))

    def _fire(self, veh: Vehicle, signal: str) -> Iterator[tuple[Any, Vehicle]]:
        """The transitions a signal sent to the automaton may fire (guards may hold)."""
        auto, mode = veh[AUTO], veh[MODE]
        if auto is None or mode is None:
            return
        trs = sorted(self.m.table.automata[auto].modes[mode].transitions, key=lambda t: t.priority)
        for tr in trs:
            if tr.signal != signal:
                continue
            yield tr, self._apply(veh, tr)
            if tr.guard is None and not tr.guard_text:
                return
        # every transition for the signal is guarded: all guards may be false, and
        # the signal is then dropped (caller yields the drop when nothing fired)

    def guard_steps(self, state: GState, a: int) -> Iterator[tuple[Label, GState]]:
        """Automaton transitions guarded by physics alone: they may fire at any time."""
        veh = state[a]
        auto, mode = veh[AUTO], veh[MODE]
        if auto is not None and mode is not None:
            for tr in self.m.table.automata[auto].modes[mode].transitions:
                if tr.signal is None and self.may_fire(tr):
                    yield (("guard", a + 1, auto, mode, tr),
                           self._with(state, a, self._apply(veh, tr)))

    def may_fire(self, tr: Any) -> bool:
        """Whether the environment may fire the guarded transition ``tr``: not
        when the instance assumes it never emits one of its signals."""
        return not (self.inst.never and self.inst.never.intersection(tr.emits))

    def env_steps(self, state: GState, a: int) -> Iterator[tuple[Label, GState]]:
        veh = state[a]
        addr = a + 1
        yield from self.guard_steps(state, a)
        # service answers, delivered inside the vehicle on the reply channel
        for k, (name, reply, args) in enumerate(veh[SERV]):
            for j, u in enumerate(veh[THREADS]):
                for kind, key, binds, spawn, c in self.inputs(u):
                    if kind != "recv" or key != reply:
                        continue
                    for answer, join in self._answers(state, a, name, args, len(binds)):
                        new = list(veh[THREADS])
                        serv = veh[SERV][:k] + veh[SERV][k + 1:]
                        if not self.fit(c, answer):
                            # discarded, as the runtime does; the thread keeps waiting
                            nveh = self._replace(veh, serv=serv, join=join)
                            yield (("discard", addr, name, args, answer),
                                   self._with(state, a, nveh))
                            continue
                        self._receive(new, j, spawn, c, binds, answer)
                        nveh = self._replace(veh, threads=tuple(new), serv=serv, join=join)
                        yield (("answer", addr, name, args, answer, c[0], u[1]),
                               self._with(state, a, nveh))

    def _answers(self, state: GState, a: int, name: str, args: tuple[Any, ...], arity: int
                 ) -> list[tuple[tuple[Any, ...], Any]]:
        veh = state[a]
        if name in JOIN_SERVICES and self.services == "rule":
            target = veh[JOIN]
            if target is not None:
                picks = [target]
            else:
                picks = [d + 1 for d in range(self.n) if d != a and state[d][ROLE] == "Follower"]
                picks = picks or [d + 1 for d in range(self.n)
                                  if d != a and state[d][ROLE] != "Leader"]
            if not picks:
                # nobody to merge in front of (every other vehicle leads): the
                # rule, like the geometry it stands for, says no
                return [((False,) + (False,) * (arity - 1), None)]
            out = []
            for p in picks:
                ok = bool(args) and args[0] == Vid(p)
                out.append(((ok,) + (False,) * (arity - 1), p))
            return out
        return [(vals, veh[JOIN]) for vals in product((False, True), repeat=arity)]


_FIELDS = {"role": ROLE, "auto": AUTO, "mode": MODE, "vars": VARS, "ldr": LDR, "peers": PEERS,
           "latch": LATCH, "threads": THREADS, "serv": SERV, "join": JOIN, "serial": SERIAL}
