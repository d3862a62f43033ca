"""The per-period scheduler: one :class:`Vehicle` runs a compiled program's
behaviors as threads over the state tables of :mod:`picc.runtime.ir`.

One call to :meth:`Vehicle.step` is one control period (``docs/semantics.md``):

1. take in what the transport delivered (offers stored per channel, ``Taken``
   wakes the offering thread, broadcasts go to the threads ready on ``r``);
2. run the threads in creation order, repeatedly, until none can make
   progress; a thread runs until it blocks or performs a call, and after a call
   it waits for the next period;
3. step the automaton on the signals sent this period;
4. hand the period's messages to the transport.

A thread is a small object holding its behavior's state tuple, a state index
and a frame (a list of values).  The interpreter dispatches on the operation's
type with an ``is`` chain ordered by how often each operation runs; nothing
is iterated in an order other than creation or arrival order, and nothing is
random, so two runs of the same inputs give the same trace.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

from picc.runtime.automaton import AutomatonRunner
from picc.runtime.io import (
    LawCall,
    LowLevel,
    ModeChange,
    ServiceRequest,
    Stats,
    StepOutput,
    make_output,
)
from picc.runtime.ir import (
    After,
    Bcast,
    BehaviorTable,
    BRecv,
    Call,
    Command,
    End,
    Fork,
    Fresh,
    Match,
    Observations,
    Operand,
    ProgramTable,
    Query,
    Recv,
    Replicate,
    Select,
    Send,
    Service,
    SigIn,
    SigOut,
    State,
    Tau,
)
from picc.runtime.kinds import Kinds, fits, receive_kinds
from picc.runtime.trace import Event
from picc.runtime.transport import Broadcast, Endpoint, Message, Offer, Taken, Withdraw
from picc.runtime.values import Chan, Value, Vid

_tnew = tuple.__new__     # Event(...) without NamedTuple's argument handling

# thread states
READY = 0       # runnable this period
BLOCKED = 1     # waiting for a communication, a signal or a Taken
YIELDED = 2     # performed a call: runnable from the next period
DONE = 3

_STATUS = ("ready", "blocked", "yielded", "done")

# registration kinds (how a waiting thread takes a value)
_PLAIN = 0      # a thread at Recv / SigIn
_BRANCH = 1     # a branch of a Select
_REPLICA = 2    # the guard of a Replicate: each receipt spawns a copy

MAX_THREADS = 100_000   # more live threads than this in one vehicle is a runaway replication
# a timeout due at t fires in a period whose time is within this of t or later
# (control time is a sum of float periods: 20 x 0.1 s is 2.0000000000000004 s)
TIME_EPS = 1e-9
_MAX_WITHDRAWN = 4096   # withdrawn offers remembered, to tell a late Taken from a stray one
# offers stored for channels no thread inputs on yet, at most: a peer (or a
# forger) flooding offers nobody reads cannot grow a vehicle's memory without
# bound; past it a new offer is dropped and counted (``offers_overflow``)
MAX_PENDING_OFFERS = 1024


class Thread:
    """A π thread: behavior, state index, frame.  Inspect with :attr:`Vehicle.threads`."""

    __slots__ = ("behavior", "frame", "gen", "offer", "pc", "polled", "rep", "since", "states",
                 "status", "tid")

    def __init__(self, tid: int, behavior: str, states: tuple[State, ...], pc: int,
                 frame: list[Value | None], status: int) -> None:
        self.tid = tid
        self.behavior = behavior
        self.states = states
        self.pc = pc
        self.frame = frame
        self.status = status
        self.gen = 0            # bumped each time the thread blocks: older registrations are stale
        # a replicator's guard: (behavior, states, guard index, frame template)
        self.rep: tuple[str, tuple[State, ...], int, list[Value | None]] | None = None
        self.polled = -1        # the period in which it last took a broadcast
        # when the thread's current timed state (a delay, a choice with a timeout)
        # became current; None when it is at no timed state
        self.since: float | None = None
        # its offer waiting for Taken: (runtime seq, index of the Send state, peer)
        self.offer: tuple[int, int, int] | None = None

    @property
    def state(self) -> State:
        return self.states[self.pc]

    @property
    def status_name(self) -> str:
        return _STATUS[self.status]

    def __repr__(self) -> str:
        st = self.states[self.pc]
        return f"<Thread {self.tid} {self.behavior}/{st.name} {_STATUS[self.status]}>"


# a registration of a waiting thread: (thread, gen, states, state index, kind)
_Reg = tuple[Thread, int, tuple[State, ...], int, int]


class _Def:
    """A definition resolved for calls: where it starts and how big its frame is."""

    __slots__ = ("behavior", "blank", "entry", "nparams", "nslots", "states")

    def __init__(self, table: BehaviorTable, name: str) -> None:
        info = table.definitions[name]
        self.behavior = table.name
        self.states = table.states
        self.entry = info.entry
        self.nslots = len(info.slots)
        self.nparams = len(info.params)
        self.blank: list[Value | None] = [None] * self.nslots

    def frame(self, args: tuple[Value | None, ...]) -> list[Value | None]:
        frame: list[Value | None] = list(args)
        if len(frame) < self.nslots:
            frame.extend([None] * (self.nslots - len(frame)))
        return frame


# a program's definitions resolved for calls, shared by every vehicle running
# it (they never change): one table a fleet's controllers all read stays in
# the CPU's caches, a table per vehicle does not.  By the program's identity
# (the program is kept with its table, so the identity is not reused)
_DEFS: dict[int, tuple[ProgramTable, dict[tuple[str, str], _Def], dict[tuple[str, int], int]]] \
    = {}
_MAX_PROGRAMS = 64


def _defs_of(program: ProgramTable) -> tuple[dict[tuple[str, str], _Def],
                                              dict[tuple[str, int], int]]:
    """The program's definitions resolved for calls, and its steady loops."""
    got = _DEFS.get(id(program))
    if got is not None and got[0] is program:
        return got[1], got[2]
    defs = {(b.name, d): _Def(b, d) for b in program.behaviors.values() for d in b.definitions}
    if len(_DEFS) >= _MAX_PROGRAMS:
        _DEFS.clear()
    steady = _steady_loops(defs)
    _DEFS[id(program)] = (program, defs, steady)
    return defs, steady


def _steady_loops(defs: Mapping[tuple[str, str], _Def]) -> dict[tuple[str, int], int]:
    """The definitions that are a steady loop, ``D = 'c1 . ... . 'ck . D``
    (``Follow = 'keep_dist . Follow``): argument-less commands other than
    ``set_ldr`` (which writes the leader register), then a call of ``D``
    itself without arguments and with no slots.  A thread at such a
    definition's entry does the same each period whatever happens around it.
    By ``(behavior, entry index)``: the number of commands it issues a period."""
    out: dict[tuple[str, int], int] = {}
    for d in defs.values():
        if d.nslots:
            continue
        pc, n = d.entry, 0
        op = d.states[pc].op
        while type(op) is Command and not op.args and op.name != "set_ldr":
            n += 1
            pc = op.next
            op = d.states[pc].op
        if type(op) is Call and not op.args and defs.get(op.target) is d:
            out[(d.behavior, d.entry)] = n
    return out


def _vals(args: tuple[Operand, ...], frame: list[Value | None]) -> tuple[Value, ...]:
    """The values of operands in a frame."""
    vals = [frame[a] if type(a) is int else a.value for a in args]  # type: ignore[union-attr]
    return tuple(vals)  # type: ignore[arg-type]


def _val(a: Operand, frame: list[Value | None]) -> Value | None:
    return frame[a] if type(a) is int else a.value  # type: ignore[union-attr]


class Vehicle:
    """One vehicle running a compiled program (see ``docs/runtime.md``).

    ``role`` names the behavior it starts in; ``leader`` is the initial value
    of the leader register; ``params`` override automaton parameters;
    ``lowlevel`` answers queries other than ``get_id`` / ``get_ldr``.
    """

    # slots: a vehicle has more attributes than CPython shares the keys of
    # (30), and without them each vehicle's would be a dict of its own, ~1.5 kB
    # read all over at every step (a fleet's thousands of them); ``__dict__``
    # and ``__weakref__`` keep other attributes and weak references possible
    __slots__ = ("__dict__", "__weakref__", "_aut", "_changes", "_commands", "_defs", "_events",
                 "_kinds", "_latched", "_ncommands", "_ndone", "_next_tid", "_npending",
                 "_ntimed", "_obs", "_offers", "_out", "_peers", "_period", "_recv_wait",
                 "_requests", "_send_wait", "_seq", "_serial", "_services", "_sig_early",
                 "_sig_mark", "_sig_to", "_sig_wait", "_stats", "_steady", "_taken_wait", "_threads", "_token", "_vid", "_withdrawn", "_yielded", "address",
                 "endpoint", "leader", "lowlevel", "now", "program", "role", "trace")

    def __init__(self, program: ProgramTable, address: int, role: str, endpoint: Endpoint, *,
                 leader: Vid | None = None, params: Mapping[str, float] | None = None,
                 lowlevel: LowLevel | None = None, trace: bool = True) -> None:
        if role not in program.behaviors:
            raise ValueError(f"no behavior {role!r} in the program "
                             f"(behaviors: {', '.join(program.behaviors)})")
        self.program = program
        self.address = address
        self.endpoint = endpoint
        self.lowlevel = lowlevel
        self.trace = trace
        self.leader: Vid | None = leader          # the leader register
        self.role = role
        # the counters; periods and commands are counted on the vehicle itself
        # (one object fewer touched per period) and copied in when read (stats)
        self._stats = Stats()
        self._ncommands = 0
        self.now = 0.0
        self._vid = Vid(address)
        self._defs, self._steady = _defs_of(program)
        self._threads: list[Thread] = []
        self._yielded: list[Thread] = []          # made a call this period
        self._ndone = 0                           # ended since the last clean-up
        self._next_tid = 0
        self._serial = 0                       # fresh names made so far
        self._seq = 0                          # offers made so far
        self._token = 0                        # service requests made so far
        self._period = 0
        self._peers: dict[Chan, int] = {}
        self._offers: dict[Chan, deque[Offer]] = {}
        self._recv_wait: dict[Chan, list[_Reg]] = {}
        # local senders waiting for a receiver: (thread, gen, values, index of the
        # Send state); a None thread is a service answer
        self._send_wait: dict[Chan, deque[tuple[Thread | None, int, tuple[Value, ...], int]]] = {}
        self._taken_wait: dict[int, Thread] = {}
        self._withdrawn: dict[int, None] = {}     # seqs of offers withdrawn, oldest first
        self._ntimed = 0                          # threads with a timer running
        self._npending = 0                        # offers stored in _offers
        self._kinds: dict[tuple[str, int], Kinds] = receive_kinds(program)
        self._sig_wait: dict[str, list[_Reg]] = {}
        self._latched: dict[str, int] = {}
        self._services: dict[int, Chan] = {}
        # per-period outputs
        self._out: list[Message] = []
        self._commands: list[tuple[str, tuple[Value, ...]]] = []
        self._requests: list[ServiceRequest] = []
        self._sig_to: list[str] = []
        # a role change in a period: the signals sent before it are the old
        # automaton's (it steps on them then), those after it the new one's
        self._sig_mark = 0
        self._sig_early: tuple[str, ...] = ()
        self._obs: Observations | None = None
        self._changes: list[ModeChange] = []
        self._events: list[Event] = []
        self._aut = AutomatonRunner(program.automata, params)
        self._aut.start(program.roles.get(role), leader)
        entry = self._defs.get((role, role))
        if entry is None:
            raise ValueError(f"behavior {role!r} has no entry definition {role!r}")
        if entry.nparams:
            raise ValueError(f"behavior {role!r} takes parameters; it cannot start a vehicle")
        self._spawn(role, entry.states, entry.entry, entry.frame(()), READY)

    # ------------------------------------------------------------ inspection
    @property
    def stats(self) -> Stats:
        """The vehicle's counters since it was made."""
        st = self._stats
        st.periods = self._period
        st.commands = self._ncommands
        return st

    @property
    def automaton(self) -> str:
        """The name of the vehicle's current automaton (``""`` if its role has none)."""
        return self._aut.name

    @property
    def mode(self) -> str:
        """The current automaton mode."""
        return self._aut.mode_name

    @property
    def leader_vars(self) -> dict[str, Vid | None]:
        """The automaton's leader variables (a copy)."""
        return dict(self._aut.leader_vars)

    @property
    def params(self) -> dict[str, float]:
        """The current automaton's parameters (defaults overridden by ``params``)."""
        return dict(self._aut.params)

    @property
    def threads(self) -> tuple[Thread, ...]:
        """The live threads in creation order."""
        return tuple(t for t in self._threads if t.status != DONE)

    @property
    def peers(self) -> dict[Chan, int]:
        """The peer table: the vehicle each channel was last exchanged with (a copy)."""
        return dict(self._peers)

    @property
    def latched(self) -> dict[str, int]:
        """Automaton outputs not yet taken by a thread (a copy)."""
        return {k: n for k, n in self._latched.items() if n}

    @property
    def pending_requests(self) -> tuple[int, ...]:
        """Tokens of service requests not answered yet."""
        return tuple(self._services)

    # ------------------------------------------------------------ the period
    def step(self, now: float, observations: Observations) -> StepOutput:
        """Run one control period at time ``now`` [s]."""
        self.now = now
        self._period += 1
        self._obs = observations
        self._take_in(now)
        self._run()
        automaton, emitted = self._step_automaton(observations, now)
        if self._sig_mark:
            emitted = self._sig_early + emitted
            self._sig_mark, self._sig_early = 0, ()
        out = self._out
        if out:
            send = self.endpoint.send
            for m in out:
                send(m, now)
            out.clear()
        aut = self._aut
        lon, lat = aut.laws()
        cmds, reqs, sigs, changes = self._commands, self._requests, self._sig_to, self._changes
        # events are made only with trace on (the list is not read otherwise)
        evs: list[Event] | tuple[()] = self._events if self.trace else ()
        result = make_output(
            now, self.role, automaton, aut.mode.table.name if aut.mode is not None else "",
            lon, lat, tuple(cmds) if cmds else (), tuple(reqs) if reqs else (),
            tuple(sigs) if sigs else (), emitted, tuple(changes) if changes else (),
            tuple(evs) if evs else ())
        if cmds:
            cmds.clear()
        if reqs:
            reqs.clear()
        if sigs:
            sigs.clear()
        if changes:
            changes.clear()
        if evs:
            evs.clear()
        return result

    # ------------------------------------------------------------ idle periods
    def idle_commands(self) -> int | None:
        """Whether the vehicle is idle: while its endpoint delivers nothing,
        each of its next periods does only what the last did, the same
        commands from the same steady loops (``Follow = 'keep_dist . Follow``)
        and nothing else -- every other thread blocked on a communication or
        a signal with no timer running, no signal latched or sent, no
        service request open, no local sender waiting, no offer of its own
        out, the automaton in a mode none of whose transitions can fire
        without a signal (so that it reads no observation), and no trace
        kept.  Returns the number of commands such a period issues, or None
        when the next period may do more.  What the vehicle's transport
        holds is the caller's to check (:meth:`skip`)."""
        if (self.trace or self._ntimed or self._services or self._send_wait
                or self._taken_wait or self._sig_to or self._out):
            return None
        mode = self._aut.mode
        if mode is not None and mode.unsignalled:
            return None
        for latched in self._latched.values():
            if latched:
                return None
        steady = self._steady
        total = 0
        for t in self._threads:
            s = t.status
            if s == BLOCKED or s == DONE:
                continue
            if s != YIELDED or t.frame:
                return None
            got = steady.get((t.behavior, t.pc))
            if got is None:
                return None
            total += got
        return total

    def skip(self, periods: int, commands: int, now: float) -> None:
        """Count ``periods`` idle periods, the last at ``now``, as run without
        running them: the counters (periods; ``commands`` each, as
        :meth:`idle_commands` said) and the clock, what :meth:`step` would
        have left after them.  Only for a vehicle that :meth:`idle_commands`
        found idle, its endpoint having delivered nothing in those periods
        (a caller that skips the steps of idle vehicles, and steps one again
        as soon as anything arrives for it)."""
        self._period += periods
        self._ncommands += periods * commands
        self.now = now

    def answer(self, token: int, values: Sequence[Value]) -> None:
        """Answer service request ``token``: ``values`` become an output on its
        reply channel inside the vehicle, taken by a thread inputting on it
        (now, or when one first does)."""
        z = self._services.pop(token, None)
        if z is None:
            raise ValueError(f"vehicle {self.address}: no pending service request {token}")
        self._send_wait.setdefault(z, deque()).append((None, 0, tuple(values), -1))
        self._wake_receivers(z)

    # ------------------------------------------------------------ 1. take in
    def _take_in(self, now: float) -> None:
        msgs = self.endpoint.poll(now)
        if msgs:
            addr = self.address
            for m in msgs:
                tp = type(m)
                if tp is Offer:
                    assert isinstance(m, Offer)
                    if m.dst != addr:
                        self._stats.misrouted += 1
                        continue
                    if m.src == addr:
                        self._stats.own_frames += 1     # a vehicle never takes its own offer
                        continue
                    if self._npending >= MAX_PENDING_OFFERS:
                        self._stats.offers_overflow += 1
                        continue
                    q = self._offers.get(m.chan)
                    if q is None:
                        q = self._offers[m.chan] = deque()
                    q.append(m)
                    self._npending += 1
                    self._wake_receivers(m.chan)
                elif tp is Taken:
                    assert isinstance(m, Taken)
                    t = self._taken_wait.pop(m.seq, None) if m.dst == addr else None
                    if t is None or t.offer is None:
                        if m.dst == addr and m.seq in self._withdrawn:
                            del self._withdrawn[m.seq]
                            self._stats.late_taken += 1    # taken as its sender gave up
                        else:
                            self._stats.misrouted += 1
                        continue
                    idx = t.offer[1]
                    t.offer = None
                    self._leave(t)
                    op = t.states[idx].op
                    assert isinstance(op, Send)
                    t.pc = op.next
                    t.gen += 1
                    t.status = READY
                elif tp is Broadcast:
                    assert isinstance(m, Broadcast)
                    if m.src != addr:
                        self._deliver_broadcast(m)
                    else:
                        self._stats.own_frames += 1
                elif tp is Withdraw:
                    assert isinstance(m, Withdraw)
                    if m.dst != addr:
                        self._stats.misrouted += 1
                    else:
                        self._withdraw_offer(m)
        failed = self.endpoint.failed()
        if failed:
            self._stats.undeliverable += len(failed)

    def _withdraw_offer(self, m: Withdraw) -> None:
        """The offerer gave up its offer ``m.seq``: drop it if no thread took it yet."""
        seq = m.seq & 0xFFFF
        for chan, q in self._offers.items():
            for o in q:
                if o.src == m.src and o.seq & 0xFFFF == seq:
                    q.remove(o)
                    self._npending -= 1
                    if not q:
                        del self._offers[chan]
                    self._stats.offers_withdrawn += 1
                    return
        self._stats.late_withdrawals += 1      # already taken: the receiver went on with it

    def _wake_receivers(self, chan: Chan) -> None:
        regs = self._recv_wait.pop(chan, None)
        if regs:
            for t, gen, _, _, _ in regs:
                if t.gen == gen and t.status == BLOCKED:
                    t.status = READY

    def _deliver_broadcast(self, m: Broadcast) -> None:
        """Give a broadcast to every thread ready on ``r``, in creation order.

        A protocol may broadcast messages of several shapes (a join request, a
        heartbeat): a listener refuses those that do not fit it.  A broadcast
        that some listener refused and none took is counted ``rejected`` once."""
        taken = refused = False
        period = self._period
        for t in list(self._threads):
            if t.status == DONE or t.polled == period:
                continue
            st = t.states[t.pc]
            op = st.op
            tp = type(op)
            if tp is BRecv:
                assert isinstance(op, BRecv)
                if not self._fits(t.behavior, t.pc, m.values):
                    refused = True
                    continue
                self._bind(t.frame, op.binds, m.values)
                t.pc = op.next
                t.status = READY
                t.polled = period
            elif tp is Replicate:
                assert isinstance(op, Replicate)
                rep = t.rep if t.rep is not None else self._replicator(t, op)
                gop = rep[1][rep[2]].op
                if type(gop) is not BRecv:
                    continue
                assert isinstance(gop, BRecv)
                if not self._fits(rep[0], rep[2], m.values):
                    refused = True
                    continue
                frame = rep[3].copy()
                self._bind(frame, gop.binds, m.values)
                t = self._spawn(rep[0], rep[1], gop.next, frame, READY)
                st = rep[1][rep[2]]
            elif tp is Select:
                assert isinstance(op, Select)
                for b in op.branches:
                    bop = t.states[b].op
                    if type(bop) is BRecv:
                        assert isinstance(bop, BRecv)
                        if not self._fits(t.behavior, b, m.values):
                            refused = True
                            continue
                        self._leave(t)
                        self._bind(t.frame, bop.binds, m.values)
                        t.pc = bop.next
                        t.gen += 1
                        t.status = READY
                        t.polled = period
                        st = t.states[b]
                        break
                else:
                    continue
            else:
                continue
            taken = True
            self._stats.broadcasts_received += 1
            for v in m.values:
                if type(v) is Chan:
                    self._set_peer(v, m.src)
            if self.trace:
                self._events.append(_tnew(Event, ("brecv", self.now, self.address, t.behavior,
                                                  st.name,
                                          st.line, t.tid, None, None, m.src, m.values)))
        if not taken:
            self._stats.broadcasts_lost += 1
            if refused:
                self._stats.rejected += 1

    # ------------------------------------------------------------ 2. run
    def _run(self) -> None:
        threads = self._threads
        if self._ndone:
            threads[:] = [t for t in threads if t.status != DONE]
            self._ndone = 0
        yielded = self._yielded
        if yielded:
            for t in yielded:
                if t.status == YIELDED:
                    t.status = READY
            yielded.clear()
        run = self._run_thread
        while True:
            progress = True
            while progress:
                progress = False
                for t in threads:           # sees the threads appended while it runs
                    if t.status == READY:
                        run(t)
                        progress = True
            # nothing else can move: timeouts that are due fire now (an answer that
            # arrived this period was taken above, so it wins over the timeout)
            if not self._ntimed or not self._fire_timeouts():
                break

    def _fire_timeouts(self) -> bool:
        """Fire every due timeout of a blocked thread, in creation order."""
        due = self.now + TIME_EPS
        fired = False
        for t in list(self._threads):
            since = t.since
            if since is None or t.status != BLOCKED:
                continue
            st = t.states[t.pc]
            op = st.op
            tp = type(op)
            if tp is After:
                assert isinstance(op, After)
                if since + op.seconds > due:
                    continue
                self._leave(t)
                t.pc = op.next
            elif tp is Select:
                assert isinstance(op, Select)
                best: After | None = None
                at = st
                for b in op.branches:
                    bop = t.states[b].op
                    if (isinstance(bop, After) and since + bop.seconds <= due
                            and (best is None or bop.seconds < best.seconds)):
                        best, at = bop, t.states[b]
                if best is None:
                    continue
                self._leave(t)
                t.pc = best.next
                st = at
            elif tp is Replicate:
                assert isinstance(op, Replicate)
                rep = t.rep if t.rep is not None else self._replicator(t, op)
                gop = rep[1][rep[2]].op
                assert isinstance(gop, After)
                if since + gop.seconds > due:
                    continue
                t.since = self.now                  # the next copy a period later
                nt = self._spawn(rep[0], rep[1], gop.next, rep[3].copy(), READY)
                self._stats.timeouts += 1
                if self.trace:
                    self._event("timeout", nt, rep[1][rep[2]])
                fired = True
                continue
            else:
                continue
            t.gen += 1
            t.status = READY
            self._stats.timeouts += 1
            if self.trace:
                self._event("timeout", t, st)
            fired = True
        return fired

    def _leave(self, t: Thread) -> None:
        """``t`` leaves its timed state or choice: stop its timer; withdraw an
        offer of a choice's output branch that another branch overtook."""
        if t.since is not None:
            t.since = None
            self._ntimed -= 1
        o = t.offer
        if o is not None:
            t.offer = None
            seq, idx, dst = o
            self._taken_wait.pop(seq, None)
            self._out.append(Withdraw(self.address, dst, seq))
            w = self._withdrawn
            w[seq] = None
            if len(w) > _MAX_WITHDRAWN:
                del w[next(iter(w))]
            self._stats.withdrawals += 1
            if self.trace:
                st = t.states[idx]
                self._events.append(_tnew(Event, ("withdraw", self.now, self.address,
                                                  t.behavior, st.name, st.line, t.tid, None,
                                                  None, dst, ())))

    def _start_timer(self, t: Thread) -> None:
        if t.since is None:
            t.since = self.now
            self._ntimed += 1

    def _fits(self, behavior: str, idx: int, values: tuple[Value, ...]) -> bool:
        """Whether the receiving state ``idx`` can take ``values``."""
        k = self._kinds.get((behavior, idx))
        return k is None or fits(k, values)

    def _bad_use(self, t: Thread, st: State, what: str, v: object) -> None:
        """A value reached a use it does not fit (a spec that uses a name in two
        ways): the thread ends, counted -- the vehicle goes on."""
        self._stats.bad_values += 1
        self._stats.last_bad_value = f"{st.name} (line {st.line}): {what} {v!r}"
        t.status = DONE
        self._ndone += 1
        self._leave(t)

    def _run_thread(self, t: Thread) -> None:
        states = t.states
        frame = t.frame
        pc = t.pc
        trace = self.trace
        while True:
            st = states[pc]
            op = st.op
            tp = type(op)
            if tp is Command:
                assert isinstance(op, Command)
                vals = _vals(op.args, frame) if op.args else ()
                self._commands.append((op.name, vals))
                self._ncommands += 1
                if op.name == "set_ldr":
                    self.leader = vals[0] if vals else None   # type: ignore[assignment]
                if trace:
                    self._events.append(_tnew(Event, ("command", self.now, self.address, t.behavior,
                                              st.name, st.line, t.tid, op.name, None, None, vals)))
                pc = op.next
            elif tp is Call:
                assert isinstance(op, Call)
                d = self._defs[op.target]
                if op.args:
                    t.frame = d.frame(_vals(op.args, frame))
                elif d.nslots or frame:
                    t.frame = d.blank.copy()
                # else the thread keeps its empty frame ('drive . Leader each
                # period): an empty frame is never written, only copied
                t.pc = d.entry
                t.status = YIELDED
                self._yielded.append(t)
                if d.behavior != t.behavior:
                    t.behavior = d.behavior
                    t.states = d.states
                    if d.behavior != self.role:
                        self._change_role(d.behavior, t, d.states[d.entry])
                return
            elif tp is Send:
                assert isinstance(op, Send)
                c = frame[op.chan]
                vals = _vals(op.args, frame) if op.args else ()
                t.pc = pc
                if type(c) is not Chan:
                    self._bad_use(t, st, "output on", c)
                    return
                if self._send(t, st, op, c, vals, pc):      # type: ignore[arg-type]
                    pc = op.next
                else:
                    return
            elif tp is Recv:
                assert isinstance(op, Recv)
                if type(frame[op.chan]) is not Chan:
                    t.pc = pc
                    self._bad_use(t, st, "input on", frame[op.chan])
                    return
                if self._recv(t, st, op, frame, pc):
                    pc = op.next
                else:
                    t.pc = pc
                    self._block(t)
                    self._register(self._recv_wait, frame[op.chan], t, states, pc,
                                   _PLAIN)
                    return
            elif tp is SigIn:
                assert isinstance(op, SigIn)
                if self._latched.get(op.name):
                    self._latched[op.name] -= 1
                    self._stats.signals_in += 1
                    if trace:
                        self._event("sig_in", t, st, name=op.name)
                    pc = op.next
                else:
                    t.pc = pc
                    self._block(t)
                    self._register(self._sig_wait, op.name, t, states, pc, _PLAIN)
                    return
            elif tp is SigOut:
                assert isinstance(op, SigOut)
                self._sig_to.append(op.name)
                self._stats.signals_out += 1
                if trace:
                    self._event("sig_out", t, st, name=op.name)
                pc = op.next
            elif tp is Query:
                assert isinstance(op, Query)
                vals = self._query(op.name)
                self._stats.queries += 1
                self._bind(frame, op.binds, vals)
                if trace:
                    self._event("query", t, st, name=op.name, values=vals)
                pc = op.next
            elif tp is Fresh:
                assert isinstance(op, Fresh)
                made = []
                for slot in op.slots:
                    self._serial += 1
                    frame[slot] = c = Chan(self.address, self._serial)
                    made.append(c)
                if trace:
                    self._event("fresh", t, st, values=tuple(made))
                pc = op.next
            elif tp is Match:
                assert isinstance(op, Match)
                nxt = self._match(op, frame)
                if nxt is None:
                    t.status = DONE
                    self._ndone += 1
                    return
                pc = nxt
            elif tp is Tau:
                assert isinstance(op, Tau)
                pc = op.next
            elif tp is Bcast:
                assert isinstance(op, Bcast)
                vals = _vals(op.args, frame) if op.args else ()
                self._out.append(Broadcast(self.address, vals))
                self._stats.broadcasts += 1
                if trace:
                    self._event("bcast", t, st, values=vals)
                pc = op.next
            elif tp is Replicate:
                assert isinstance(op, Replicate)
                t.pc = pc
                self._replicate(t, op)
                return
            elif tp is Fork:
                assert isinstance(op, Fork)
                for b in op.branches:
                    self._spawn(t.behavior, states, b, frame.copy(), READY)
                t.status = DONE
                self._ndone += 1
                return
            elif tp is Select:
                assert isinstance(op, Select)
                t.pc = pc
                nxt = self._select(t, st, op, frame)
                if nxt is None:
                    return
                pc = nxt
            elif tp is Service:
                assert isinstance(op, Service)
                vals = _vals(op.args, frame) if op.args else ()
                self._token += 1
                z = frame[op.reply]
                if type(z) is not Chan:
                    t.pc = pc
                    self._bad_use(t, st, f"service {op.name} with the reply channel", z)
                    return
                self._services[self._token] = z
                self._requests.append(ServiceRequest(self._token, op.name, vals))
                self._stats.requests += 1
                if trace:
                    self._event("service", t, st, name=op.name, chan=z, values=vals)
                pc = op.next
            elif tp is BRecv:
                # broadcasts are taken only when they arrive (step 1)
                t.pc = pc
                self._block(t)
                return
            elif tp is After:
                # a delay: the timer fires it once the run phase is quiet
                t.pc = pc
                self._block(t)
                self._start_timer(t)
                return
            elif tp is End:
                t.status = DONE
                self._ndone += 1
                return
            else:
                raise RuntimeError(f"{st.name}: unknown operation {op!r}")

    # ------------------------------------------------------------ operations
    def _event(self, kind: str, t: Thread, st: State, *, name: str | None = None,
               chan: Chan | None = None, peer: int | None = None,
               values: tuple[Value, ...] = ()) -> None:
        self._events.append(_tnew(Event, (kind, self.now, self.address, t.behavior, st.name,
                                          st.line,
                                  t.tid, name, chan, peer, values)))

    def _spawn(self, behavior: str, states: tuple[State, ...], pc: int,
               frame: list[Value | None], status: int) -> Thread:
        t = Thread(self._next_tid, behavior, states, pc, frame, status)
        self._next_tid += 1
        self._threads.append(t)
        self._stats.threads_spawned += 1
        if len(self._threads) > MAX_THREADS:
            raise RuntimeError(f"vehicle {self.address}: more than {MAX_THREADS} threads "
                               f"(a replication that never stops?)")
        return t

    def _block(self, t: Thread) -> None:
        t.status = BLOCKED
        t.gen += 1

    def _register(self, table: dict[Any, list[_Reg]], key: object, t: Thread,
                  states: tuple[State, ...],
                  idx: int, kind: int) -> None:
        regs = table.get(key)
        if regs is None:
            table[key] = [(t, t.gen, states, idx, kind)]
        else:
            regs[:] = [r for r in regs if r[0].gen == r[1] and r[0].status == BLOCKED]
            regs.append((t, t.gen, states, idx, kind))

    def _bind(self, frame: list[Value | None], binds: tuple[int, ...],
              values: tuple[Value, ...]) -> None:
        if len(binds) != len(values):
            self._stats.arity_mismatches += 1
        for slot, v in zip(binds, values):
            frame[slot] = v

    def _set_peer(self, chan: Chan, addr: int) -> None:
        self._peers[chan] = addr
        waiting = self._send_wait.get(chan)
        if waiting:
            # senders that waited for a local receiver: now the name has a peer
            keep: deque[tuple[Thread | None, int, tuple[Value, ...], int]] = deque()
            for entry in waiting:
                t, gen, vals, idx = entry
                if t is None:
                    keep.append(entry)
                elif t.gen == gen and t.status == BLOCKED and t.offer is None:
                    self._offer(t, chan, vals, addr, idx)
            if keep:
                self._send_wait[chan] = keep
            else:
                del self._send_wait[chan]

    def _offer(self, t: Thread, chan: Chan, vals: tuple[Value, ...], dst: int, idx: int) -> None:
        """Offer ``vals`` on ``chan`` to ``dst`` for the Send state ``idx`` of ``t``."""
        if self.trace:
            st = t.states[idx]
            self._events.append(_tnew(Event, ("send", self.now, self.address, t.behavior, st.name,
                                      st.line, t.tid, None, chan, dst, vals)))
        self._seq += 1
        self._out.append(Offer(self.address, dst, self._seq, chan, vals))
        self._taken_wait[self._seq] = t
        t.offer = (self._seq, idx, dst)
        self._stats.offers += 1
        for v in vals:
            if type(v) is Chan:
                self._peers[v] = dst

    def _send(self, t: Thread, st: State, op: Send, c: Chan, vals: tuple[Value, ...],
              idx: int) -> bool:
        """An output; True if it completed (local synchronisation)."""
        self._stats.sends += 1
        if self._send_local(t, st, c, vals):
            return True
        self._block(t)
        self._offer_or_wait(t, c, vals, idx)
        return False

    def _offer_or_wait(self, t: Thread, c: Chan, vals: tuple[Value, ...], idx: int) -> None:
        """The blocked thread ``t`` outputs ``vals`` on ``c`` (its Send state ``idx``):
        an offer to the channel's peer, else a wait for a local receiver or a peer."""
        d = self._peers.get(c)
        if d is not None:
            self._offer(t, c, vals, d, idx)
        else:
            q = self._send_wait.get(c)
            if q is None:
                q = self._send_wait[c] = deque()
            q.append((t, t.gen, vals, idx))

    def _send_local(self, t: Thread, st: State, c: Chan, vals: tuple[Value, ...]) -> bool:
        """Synchronise with a thread of this vehicle waiting to input on ``c``."""
        regs = self._recv_wait.get(c)
        if regs:
            while regs:
                r = regs[0]
                rt = r[0]
                if rt.gen != r[1] or rt.status != BLOCKED:
                    regs.pop(0)
                    continue
                if r[4] != _REPLICA:
                    regs.pop(0)
                if not regs:
                    del self._recv_wait[c]
                self._stats.local_syncs += 1
                if self.trace:
                    self._event("send", t, st, chan=c, peer=self.address, values=vals)
                self._deliver_local(r, c, vals)
                return True
            del self._recv_wait[c]
        return False

    def _deliver_local(self, r: _Reg, c: Chan, vals: tuple[Value, ...]) -> None:
        """A local output reaches the waiting thread of registration ``r``."""
        rt, _, states, idx, kind = r
        ist = states[idx]
        iop = ist.op
        assert isinstance(iop, Recv)
        self._stats.receives += 1
        if kind == _REPLICA:
            assert rt.rep is not None
            frame = rt.rep[3].copy()
            self._bind(frame, iop.binds, vals)
            nt = self._spawn(rt.rep[0], states, iop.next, frame, READY)
            if self.trace:
                self._event("recv", nt, ist, chan=c, peer=self.address, values=vals)
        else:
            self._leave(rt)
            self._bind(rt.frame, iop.binds, vals)
            rt.pc = iop.next
            rt.status = READY
            if self.trace:
                self._event("recv", rt, ist, chan=c, peer=self.address, values=vals)

    def _take(self, c: Chan, kinds: Kinds | None) -> tuple[tuple[Value, ...], int | None,
                                                           int] | None:
        """An output waiting on ``c`` for an input that needs ``kinds``: a remote
        offer (oldest first), else a local sender or a service answer.  Returns
        (values, remote peer, how: 0 remote, 1 local, 2 answer).  A remote offer
        or an answer whose values do not fit is dropped and counted."""
        q = self._offers.get(c)
        while q:
            o = q.popleft()
            self._npending -= 1
            if not q:
                del self._offers[c]
            if kinds is not None and not fits(kinds, o.values):
                self._stats.rejected += 1          # never answered: its sender may time out
                q = self._offers.get(c)
                continue
            self._out.append(Taken(self.address, o.src, o.seq))
            self._set_peer(c, o.src)
            for v in o.values:
                if type(v) is Chan:
                    self._set_peer(v, o.src)
            return o.values, o.src, 0
        w = self._send_wait.get(c)
        while w:
            st_, gen, vals, idx = w.popleft()
            if not w:
                del self._send_wait[c]
            if st_ is None:
                if kinds is not None and not fits(kinds, vals):
                    self._stats.rejected += 1
                    w = self._send_wait.get(c)
                    continue
                self._stats.answers += 1
                return vals, None, 2
            if st_.gen == gen and st_.status == BLOCKED and st_.offer is None:
                op = st_.states[idx].op
                assert isinstance(op, Send)
                self._leave(st_)
                if self.trace:
                    sst = st_.states[idx]
                    self._events.append(_tnew(Event, ("send", self.now, self.address, st_.behavior,
                                              sst.name, sst.line, st_.tid, None, c,
                                              self.address, vals)))
                st_.pc = op.next
                st_.gen += 1
                st_.status = READY
                self._stats.local_syncs += 1
                return vals, self.address, 1
        return None

    def _recv(self, t: Thread, st: State, op: Recv, frame: list[Value | None], idx: int) -> bool:
        c = frame[op.chan]
        got = self._take(c, self._kinds.get((t.behavior, idx)))  # type: ignore[arg-type]
        if got is None:
            return False
        vals, peer, how = got
        self._bind(frame, op.binds, vals)
        self._stats.receives += 1
        if self.trace:
            self._event("answer" if how == 2 else "recv", t, st, chan=c,  # type: ignore[arg-type]
                        peer=peer, values=vals)
        return True

    def _query(self, name: str) -> tuple[Value, ...]:
        if name == "get_id":
            return (self._vid,)
        if name == "get_ldr":
            return (self.leader,)   # type: ignore[return-value]
        if self.lowlevel is None:
            raise RuntimeError(f"vehicle {self.address}: query {name} needs a low-level layer "
                               f"(Vehicle(..., lowlevel=...))")
        return tuple(self.lowlevel.query(name, self))

    def _match(self, op: Match, frame: list[Value | None]) -> int | None:
        subject = _val(op.subject, frame)
        for operand, target in op.arms:
            v = _val(operand, frame)
            if v == subject and type(v) is type(subject):
                return target
        return op.default

    def _select(self, t: Thread, st: State, op: Select, frame: list[Value | None]) -> int | None:
        """Commit to the first branch able to proceed; its state after the
        branch's first action, or None (blocked, registered on its inputs, its
        output offered, its timer running).  Timeout branches are never taken
        here: they fire once the period's run phase is quiet (:meth:`_fire_timeouts`)."""
        states = t.states
        send_at = -1
        timed = False
        for b in op.branches:
            bst = states[b]
            bop = bst.op
            tb = type(bop)
            if tb is Tau:
                assert isinstance(bop, Tau)
                self._leave(t)
                return bop.next
            if tb is Match:
                assert isinstance(bop, Match)
                nxt = self._match(bop, frame)
                if nxt is not None:
                    self._leave(t)
                    return nxt
            elif tb is Recv:
                assert isinstance(bop, Recv)
                if type(frame[bop.chan]) is not Chan:
                    self._stats.bad_values += 1      # this branch can never proceed
                    continue
                if self._recv(t, bst, bop, frame, b):
                    self._leave(t)
                    return bop.next
            elif tb is SigIn:
                assert isinstance(bop, SigIn)
                if self._latched.get(bop.name):
                    self._latched[bop.name] -= 1
                    self._stats.signals_in += 1
                    if self.trace:
                        self._event("sig_in", t, bst, name=bop.name)
                    self._leave(t)
                    return bop.next
            elif tb is Send:
                assert isinstance(bop, Send)
                c = frame[bop.chan]
                if type(c) is not Chan:
                    self._stats.bad_values += 1
                    continue
                if t.offer is None:
                    vals = _vals(bop.args, frame) if bop.args else ()
                    if self._send_local(t, bst, c, vals):   # type: ignore[arg-type]
                        self._stats.sends += 1
                        self._leave(t)
                        return bop.next
                    send_at = b
            elif tb is After:
                timed = True
            elif tb is not BRecv:
                raise RuntimeError(f"{bst.name} (line {bst.line}): a choice branch must start "
                                   f"with an input, tau, a match or after(t)")
        self._block(t)
        if timed:
            self._start_timer(t)
        for b in op.branches:
            bop = states[b].op
            if type(bop) is Recv:
                assert isinstance(bop, Recv)
                if type(frame[bop.chan]) is Chan:
                    self._register(self._recv_wait, frame[bop.chan], t, states, b, _BRANCH)
            elif type(bop) is SigIn:
                assert isinstance(bop, SigIn)
                self._register(self._sig_wait, bop.name, t, states, b, _BRANCH)
        if send_at >= 0:
            bop = states[send_at].op
            assert isinstance(bop, Send)
            c = frame[bop.chan]
            vals = _vals(bop.args, frame) if bop.args else ()
            self._stats.sends += 1
            self._offer_or_wait(t, c, vals, send_at)  # type: ignore[arg-type]
        return None

    def _replicator(self, t: Thread, op: Replicate) -> tuple[str, tuple[State, ...], int,
                                                             list[Value | None]]:
        """Set up a replicator's guard: the frame every copy starts from."""
        if op.target is None:
            rep = (t.behavior, t.states, op.guard, t.frame)
        else:
            d = self._defs[op.target]
            rep = (d.behavior, d.states, op.guard,
                   d.frame(_vals(op.args, t.frame) if op.args else ()))
        t.rep = rep
        return rep

    def _replicate(self, t: Thread, op: Replicate) -> None:
        """A replicator's turn: every output already waiting for its guard
        spawns a copy; then it waits (registered on the guard's input)."""
        rep = t.rep if t.rep is not None else self._replicator(t, op)
        behavior, states, g, template = rep
        gst = states[g]
        gop = gst.op
        tg = type(gop)
        self._block(t)
        if tg is Recv:
            assert isinstance(gop, Recv)
            c = template[gop.chan]
            if type(c) is not Chan:
                self._bad_use(t, gst, "replicated input on", c)
                return
            kinds = self._kinds.get((behavior, g))
            while True:
                got = self._take(c, kinds)
                if got is None:
                    break
                vals, peer, how = got
                frame = template.copy()
                self._bind(frame, gop.binds, vals)
                self._stats.receives += 1
                nt = self._spawn(behavior, states, gop.next, frame, READY)
                if self.trace:
                    self._event("answer" if how == 2 else "recv", nt, gst, chan=c,
                                peer=peer, values=vals)
            self._register(self._recv_wait, c, t, states, g, _REPLICA)
        elif tg is SigIn:
            assert isinstance(gop, SigIn)
            while self._latched.get(gop.name):
                self._latched[gop.name] -= 1
                self._stats.signals_in += 1
                nt = self._spawn(behavior, states, gop.next, template.copy(), READY)
                if self.trace:
                    self._event("sig_in", nt, gst, name=gop.name)
            self._register(self._sig_wait, gop.name, t, states, g, _REPLICA)
        elif tg is After:
            self._start_timer(t)            # each time it fires, a copy starts
        elif tg is not BRecv:
            raise RuntimeError(f"{gst.name} (line {gst.line}): replication must be "
                               f"input-guarded")

    def _change_role(self, behavior: str, t: Thread, st: State) -> None:
        if len(self._sig_to) > self._sig_mark and self._obs is not None:
            # the signals sent so far this period were sent to the automaton
            # of the old role: it takes them now, as at a period's end but
            # only a transition on a signal ('lead . Leader: FollowerHA takes
            # lead), and the new role's automaton, if another, starts after
            _, emitted = self._step_automaton(self._obs, self.now, signals_only=True)
            self._sig_early += emitted
            self._sig_mark = len(self._sig_to)
        old_aut, old_mode = self._aut.name, self._aut.mode_name
        self.role = behavior
        self._stats.role_changes += 1
        if self.trace:
            self._event("role", t, st, name=behavior)
        bound = self.program.roles.get(behavior)
        if bound != (self._aut.name or None):
            self._aut.start(bound, self.leader)
            self._changes.append(ModeChange(self.now, old_aut, old_mode, self._aut.name,
                                            self._aut.mode_name, st.line, None, (), "role"))

    # ------------------------------------------------------------ 3. automaton
    def _step_automaton(self, obs: Observations, now: float, signals_only: bool = False
                        ) -> tuple[str, tuple[str, ...]]:
        aut = self._aut
        sigs = self._sig_to[self._sig_mark:] if self._sig_mark else self._sig_to
        if not sigs and aut.mode is not None and not aut.mode.unsignalled:
            return aut.name, ()             # no signal, and every transition needs one
        fired, change, dropped, ignored = aut.step(sigs, obs, self.leader, now, signals_only)
        if dropped:
            self._stats.dropped_signals += dropped
        if ignored:
            self._stats.ignored_signals += ignored
        if fired is None:
            return aut.name, ()
        assert change is not None
        self._changes.append(change)
        self._stats.transitions += 1
        for s in fired.emits:
            self._latched[s] = self._latched.get(s, 0) + 1
            regs = self._sig_wait.pop(s, None)
            if regs:
                for rt, gen, _, _, _ in regs:
                    if rt.gen == gen and rt.status == BLOCKED:
                        rt.status = READY
        return aut.name, fired.emits


__all__ = ["BLOCKED", "DONE", "READY", "YIELDED", "LawCall", "Thread", "Vehicle"]
