"""The runtime's time-triggered schedule as the verifier's successor relation
(``picc verify --schedule periodic``).

A step of this semantics is one control period of one vehicle, computed the
way :meth:`picc.runtime.engine.Vehicle.step` computes it
(``docs/semantics.md``, "Scheduling (one control period)"):

1. **take in**: offers other vehicles made to it are on the bus (a sender
   waiting at an output whose channel's peer is this vehicle); the
   environment may answer one pending service request whose reply a thread
   waits for; broadcasts were delivered when they were sent (the receiver's
   state cannot change between the sender's period and its own next one but
   by other deliveries, which keep their order);
2. **run** the threads in creation order, pass after pass, until none can
   move: a thread runs until it blocks or performs a call, and a thread that
   called waits for the next period; an output synchronises with a local
   input that was already waiting, else becomes an offer to the channel's
   peer, else waits for a local input; an input takes a waiting offer (the
   bus may have delivered any of several first: every order is explored),
   else a local sender, else the environment's answer; a choice commits to
   its first branch able to go on.  In a period after a **long wait** every
   timer that was running before the period fires, in creation order, and
   the threads run again;
3. **step the automaton** on the signals sent in this period: at most one
   transition fires, the first in (priority, source order) whose signal was
   sent and whose guard holds (a guard is physics: it may hold or not); the
   signals it emits are latched for the threads' next period; a signal the
   automaton did not take is dropped;
4. the period's offers and broadcasts are on the bus for the next period of
   their receivers (a zero-latency bus; the replay holds offers back so that
   a receiver takes several in the counterexample's order).

Vehicles take their periods in any order, one at a time.  A period that
changes nothing (the leader's ``'drive . Leader``) is no step; for the
terminal-state checks a period of inert threads alone is stuttering and one
that did other work in place goes on (:meth:`PeriodicSemantics.successors_marked`).
Invariants are checked between periods — where the generated controllers can
be observed; a signal dropped in a first period is an orphan too
(:meth:`PeriodicSemantics.startup_dropped`).

Threads keep their creation order in the state (the canonical form does not
sort them), since the runtime runs them in that order.  What this schedule
does not follow of the runtime: a thread that performed a call in the
period before is taken as waiting already (the runtime registers it as
waiting only once it runs again); a timed replication starts a copy only
while no earlier copy runs (the bound of the interleaving semantics); the
faults ``loss`` and ``crash`` are not supported with this schedule.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from picc.runtime.ir import (
    After,
    Bcast,
    BRecv,
    Call,
    Fork,
    Match,
    Recv,
    Replicate,
    Select,
    Send,
    SigIn,
    SigOut,
    Tau,
)
from picc.runtime.values import Chan
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.state import LATCH, PEERS, SERV, THREADS, GState
from picc.verify.step import (
    IN_PLACE,
    STEP,
    STUTTER,
    Label,
    Semantics,
    Thread,
    _chans,
    _set_peers,
    _val,
)

FRESH = 1       # moved to its state in this period and not run there yet
YIELDED = 2     # performed a call in this period
MOVED = 4       # moved in this period (its timer, if any, started in this period)

MAX_PASSES = 10_000
# the steps an inert thread can take (its state says whether it is inert)
INERT_STEPS = frozenset({"cmd", "tau", "fork", "call", "after", "timeout"})
READY = 11      # the vehicle field this schedule adds: per thread, 1 if it runs next period


@dataclass
class _Run:
    """One period of one vehicle in progress (copied where it branches)."""

    state: GState
    flags: list[int]
    labels: list[Label] = field(default_factory=list)
    signals: list[int] = field(default_factory=list)   # indices of sigout labels, in order
    answer: tuple[Any, tuple[Any, ...], Label] | None = None   # (reply chan, values, label)
    gone: bool = False      # the thread last attempted ended (the next one is at its index)

    def copy(self) -> _Run:
        return _Run(self.state, list(self.flags), list(self.labels), list(self.signals),
                    self.answer)


def flatten(labels: list[Label]) -> list[Label]:
    """The fine-grained steps of a periodic counterexample (its periods' steps in order)."""
    out: list[Label] = []
    for lab in labels:
        if lab[0] == "period":
            out.extend(lab[4])
        else:
            out.append(lab)
    return out


class PeriodicSemantics(Semantics):
    """Successors of global states under the runtime's periodic schedule."""

    ordered_threads = True

    def __init__(self, model: Model, instance: Instance, *, services: str = "rule") -> None:
        super().__init__(model, instance, services=services, freeze_inert=False, startup=False)
        self.startup_labels: list[Label] = []
        self._deferring = False

    def initial(self) -> GState:
        """The vehicles start together: each runs its first period (in address
        order, with no service answer, no timeout, no guard), and the
        broadcasts of these periods reach the others after all of them ran,
        as in a simulation where every vehicle steps at the same times.  The
        first periods are kept in :attr:`startup_labels` (a replay runs them)."""
        state = tuple(v + ((1,) * len(v[THREADS]),) for v in super().initial())
        self.startup_labels = []
        self._deferring = True
        try:
            for a in range(self.n):
                first = next((lab, s2) for lab, s2 in self.periods(state, a, first=True))
                self.startup_labels.append(first[0])
                state = first[1]
        finally:
            self._deferring = False
        for a, lab in enumerate(self.startup_labels):
            sub = list(lab[4])
            for k, x in enumerate(sub):
                if x[0] == "bcast" and x[5] is None:       # deferred: delivered now
                    got, state = self._broadcast(state, a, x[4])
                    sub[k] = x[:5] + (got,)
            self.startup_labels[a] = lab[:4] + (tuple(sub),) + lab[5:]
        return state

    def _broadcast(self, state: GState, a: int, values: tuple[Any, ...]
                   ) -> tuple[tuple[int, ...], GState]:
        """``values`` broadcast by vehicle ``a`` reach every input ready on
        ``r`` of every other vehicle (as :meth:`Semantics.thread_steps` does)."""
        s2 = list(state)
        got = self._deliver_bcast(s2, a, values)
        return tuple(got), self._woken(state, tuple(s2), a)

    @staticmethod
    def dropped_signal(lab: Label) -> str | None:
        if lab[0] == "period":
            return next((s[4] for s in lab[4] if s[0] == "sigout" and s[5] is None), None)
        return Semantics.dropped_signal(lab)

    def startup_dropped(self) -> str | None:
        """A signal dropped in a vehicle's first period (the initial state is
        the one after them: the explorer sees no step of theirs)."""
        return next((d for d in map(self.dropped_signal, self.startup_labels)
                     if d is not None), None)

    def successors(self, state: GState) -> Iterator[tuple[Label, GState]]:
        for a in range(self.n):
            for lab, s2 in self.periods(state, a):
                if s2 != state:
                    yield lab, s2

    def successors_marked(self, state: GState) -> Iterator[tuple[Label, GState, int]]:
        """Every period, each with how it counts for the terminal-state checks:
        a period in which only inert threads moved (an endless command loop
        with a delay in it) is STUTTER, as an inert thread's step is for the
        interleaving search; a period that did other work and came back to
        its state (a beacon's broadcast, a loop's request answered) is
        IN_PLACE: it goes on, as its single steps do in the interleaving
        search.  So both schedules call the same states terminal
        (docs/verifier.md, Properties)."""
        inert = self.inert_at
        for a in range(self.n):
            veh = state[a]
            # a thread that was ready (it made a call in its last period) runs
            # at its new state in this one, where a timer it waits with is not
            # due yet: a period it spends there, blocked, makes the timer due
            # in the next, so it is a step even if only inert threads moved
            due = any(r and not inert[t[0]][t[1]] and self._timed(t)
                      for t, r in zip(veh[THREADS], veh[READY]))
            for lab, s2 in self.periods(state, a):
                steps = lab[4]
                if steps and not due and all(x[0] in INERT_STEPS and inert[x[2]][x[3]]
                                             for x in steps):
                    yield lab, s2, STUTTER
                elif s2 != state:
                    yield lab, s2, STEP
                elif steps:
                    yield lab, s2, IN_PLACE

    # ------------------------------------------------------------ one period
    def periods(self, state: GState, a: int, first: bool = False
                ) -> Iterator[tuple[Label, GState]]:
        """Every way vehicle ``a`` can run one control period from ``state``
        (``first``: its first period, with no answer, timeout or guard)."""
        veh = state[a]
        # a ready thread runs at its state first in this period: a timer it starts
        # there is not due before the next one
        flags = [FRESH | MOVED if r else 0 for r in veh[READY]]
        starts: list[_Run] = [_Run(state, flags)]
        for k, (name, reply, args) in enumerate(veh[SERV]):
            waiting = [c for u in veh[THREADS] for kind, key, _, _, c in self.inputs(u)
                       if kind == "recv" and key == reply]
            if not waiting:
                continue
            for answer, join in self._answers(state, a, name, args, len(self._binds_on(veh, reply))):
                serv = veh[SERV][:k] + veh[SERV][k + 1:]
                s0 = self._with(state, a, self._replace(veh, serv=serv, join=join))
                lab = ("answer", a + 1, name, args, answer)
                starts.append(_Run(s0, list(flags), answer=(reply, answer, lab)))
        timed = self._timers(veh) and not first
        if first:
            starts = starts[:1]
        for run in starts:
            for wait in ((False, True) if timed else (False,)):
                for done in self._run(run.copy(), a, wait):
                    for final in self._automaton(done, a, first):
                        v2 = final.state[a]
                        ready = tuple(1 if f & YIELDED else 0 for f in final.flags)
                        s2 = self._with(final.state, a, v2[:READY] + (ready,))
                        ans = run.answer[2] if run.answer is not None else None
                        # a first period has wait None: its broadcasts go out
                        # once every vehicle ran its first period
                        yield (("period", a + 1, None if first else wait, ans,
                                tuple(final.labels),
                                (v2[1], v2[2])), s2)

    def _binds_on(self, veh: Any, reply: Any) -> tuple[int, ...]:
        for u in veh[THREADS]:
            for kind, key, binds, _, _ in self.inputs(u):
                if kind == "recv" and key == reply:
                    return binds
        return ()

    def _timers(self, veh: Any) -> bool:
        return any(self._timed(t) for t in veh[THREADS])

    def _timed(self, t: Any) -> bool:
        """Does thread ``t`` wait with a timer running (a delay, a choice with a
        timeout, a timed replication)?"""
        op = self.ops[t[0]][t[1]]
        if isinstance(op, After):
            return True
        if isinstance(op, Select) and any(
                isinstance(self.ops[t[0]][b], After) for b in op.branches):
            return True
        if isinstance(op, Replicate):
            gbeh = op.target[0] if op.target is not None else t[0]
            if isinstance(self.m.behaviors[gbeh].states[op.guard].op, After):
                return True
        return False

    # ------------------------------------------------------------ 2. run
    def _run(self, run: _Run, a: int, wait: bool) -> Iterator[_Run]:
        """The run phase (and, after a long wait, the timeouts), every branch."""
        todo = [(run, 0, False)]
        while todo:
            cur, start, fired = todo.pop()
            for res, quiet in self._passes(cur, a, start):
                if not quiet:
                    todo.append(res)
                    continue
                if wait and not fired:
                    nxt = self._timeouts(res, a)
                    if nxt is not None:
                        todo.append((nxt, 0, True))
                        continue
                yield res

    def _passes(self, run: _Run, a: int, start: int
                ) -> Iterator[tuple[Any, bool]]:
        """Run passes from thread ``start`` on; at a branch point yield the
        branches as (run, resume index, fired) to be continued, else
        (run, True) once nothing can move."""
        for _ in range(MAX_PASSES):
            progress = False
            i = start
            start = 0
            while i < len(run.state[a][THREADS]):
                if run.flags[i] & YIELDED:
                    i += 1
                    continue
                outcomes = self._attempt(run, a, i)
                if outcomes is None:            # blocked
                    i += 1
                    continue
                if len(outcomes) > 1:
                    for o in outcomes:
                        yield (o, i if o.gone or o.flags[i] & FRESH else i + 1, False), False
                        o.gone = False
                    return
                run = outcomes[0]
                progress = True
                if run.gone:                    # it ended: the next thread is at i
                    run.gone = False
                    continue
                if not run.flags[i] & YIELDED and run.flags[i] & FRESH:
                    continue                    # the same thread goes on
                i += 1
            if not progress:
                yield run, True
                return
        raise RuntimeError("a period's run phase did not settle (a runaway loop)")

    def _attempt(self, run: _Run, a: int, i: int) -> list[_Run] | None:
        """One action of thread ``i``: the runs it leads to (several where the
        bus's order is open), or None when it blocks (an offer made, if any)."""
        state = run.state
        veh = state[a]
        t = veh[THREADS][i]
        beh, st, frame = t
        op = self.ops[beh][st]
        if isinstance(op, Send):
            return self._send(run, a, i, t, st, op)
        if isinstance(op, Recv):
            return self._take(run, a, i, t, op, spawn=False)
        if isinstance(op, Replicate):
            gbeh, gframe = self._guard_frame(beh, frame, op)
            gop = self.m.behaviors[gbeh].states[op.guard].op
            if isinstance(gop, Recv):
                return self._take(run, a, i, (gbeh, op.guard, gframe), gop, spawn=True)
            if isinstance(gop, SigIn) and gop.name in veh[LATCH]:
                return [self._sigin(run, a, i, t, gop, spawn=True)]
            self._settle(run, i)
            return None
        if isinstance(op, SigIn):
            if op.name in veh[LATCH]:
                return [self._sigin(run, a, i, t, op, spawn=False)]
            self._settle(run, i)
            return None
        if isinstance(op, Select):
            return self._choice(run, a, i, t, op)
        if isinstance(op, (BRecv, After)):
            self._settle(run, i)
            return None
        if isinstance(op, SigOut):
            new = list(veh[THREADS])
            new[i] = self.thread(beh, op.next, frame)
            r = run.copy()
            r.signals.append(len(r.labels))
            r.labels.append(("sigout", a + 1, beh, st, op.name, None))
            r.state = self._with(state, a, self._replace(veh, threads=tuple(new)))
            r.flags[i] = FRESH | MOVED
            return [r]
        if isinstance(op, Bcast) and self._deferring:
            # a first period: delivered once every vehicle ran its first period
            new = list(veh[THREADS])
            new[i] = self.thread(beh, op.next, frame)
            r = run.copy()
            values = tuple(_val(frame, o) for o in op.args)
            r.labels.append(("bcast", a + 1, beh, st, values, None))
            r.flags[i] = FRESH | MOVED
            r.state = self._with(state, a, self._replace(veh, threads=tuple(new)))
            return [r]
        if isinstance(op, Fork):
            # the runtime ends the forking thread and starts its branches last
            new = list(veh[THREADS])
            del new[i]
            new.extend(self.thread(beh, b, frame) for b in op.branches)
            r = run.copy()
            del r.flags[i]
            r.flags.extend([FRESH | MOVED] * len(op.branches))
            r.labels.append(("fork", a + 1, beh, st))
            r.gone = True
            r.state = self._with(state, a, self._replace(veh, threads=tuple(new)))
            return [r]
        if (isinstance(op, Call) and run.signals and op.target[0] != beh
                and op.target[1] == op.target[0]):
            return self._signals_then_role(run, a, i)
        out = []
        for lab, s2 in self.thread_steps(state, a, i, t):
            r = run.copy()
            r.labels.append(lab)
            self._track(r, a, i, s2, yielded=isinstance(op, Call))
            out.append(r)
        return out or None

    def _signals_then_role(self, run: _Run, a: int, i: int) -> list[_Run] | None:
        """Thread ``i`` changes the role after signals were sent this period:
        the old role's automaton takes them first, a transition on a signal
        as at a period's end (the runtime's rule, docs/semantics.md,
        "Scheduling"), then the role changes."""
        out = []
        for r0 in self._automaton(run, a, signals_only=True):
            r0.signals = []
            t = r0.state[a][THREADS][i]
            for lab, s2 in self.thread_steps(r0.state, a, i, t):
                r = r0.copy()
                r.labels.append(lab)
                self._track(r, a, i, s2, yielded=True)
                out.append(r)
        return out or None

    def _settle(self, run: _Run, i: int) -> None:
        run.flags[i] &= ~FRESH

    def _track(self, r: _Run, a: int, i: int, s2: GState, *, yielded: bool = False) -> None:
        """``r`` moves to ``s2``, in which thread ``i`` of vehicle ``a`` moved
        (or ended) and threads may have been appended."""
        before = len(r.state[a][THREADS])
        after = len(s2[a][THREADS])
        if after < before:
            del r.flags[i]
            r.gone = True
        else:
            r.flags[i] = (YIELDED if yielded else FRESH) | MOVED
            r.flags.extend([FRESH | MOVED] * (after - before))
        r.state = self._woken(r.state, s2, a)

    def _woken(self, old: GState, new: GState, a: int) -> GState:
        """``new`` with the threads of vehicles other than ``a`` that moved
        since ``old`` (a broadcast taken, an offer taken) marked ready: the
        runtime runs them in their vehicle's next period."""
        out: list[Any] | None = None
        for d in range(self.n):
            if d == a or new[d] is old[d]:
                continue
            ot, nt = old[d][THREADS], new[d][THREADS]
            ready = list(new[d][READY])
            ready.extend([1] * (len(nt) - len(ready)))
            for k, u in enumerate(nt):
                if k >= len(ot) or u != ot[k]:
                    ready[k] = 1
            if out is None:
                out = list(new)
            out[d] = new[d][:READY] + (tuple(ready),)
        return tuple(out) if out is not None else new

    def _sigin(self, run: _Run, a: int, i: int, t: Thread, op: SigIn, *, spawn: bool) -> _Run:
        veh = run.state[a]
        beh, st, frame = t
        new = list(veh[THREADS])
        if spawn:
            gop = op
            gbeh, gframe = self._guard_frame(beh, frame, self.ops[beh][st])  # type: ignore[arg-type]
            new.append(self.thread(gbeh, gop.next, gframe))
        else:
            new[i] = self.thread(beh, op.next, frame)
        latch = tuple(x for x in veh[LATCH] if x != op.name)
        r = run.copy()
        r.labels.append(("sigin", a + 1, beh, st, op.name))
        s2 = self._with(run.state, a, self._replace(veh, threads=tuple(new), latch=latch))
        if spawn:
            r.flags.append(FRESH | MOVED)
            r.flags[i] |= FRESH
            r.state = s2
        else:
            self._track(r, a, i, s2)
        return r

    # ------------------------------------------------------------ outputs
    def _local_receiver(self, run: _Run, a: int, i: int, chan: Chan, values: tuple[Any, ...]
                        ) -> tuple[int, Any] | None:
        """The first thread of vehicle ``a`` already waiting to input on ``chan``."""
        for j, u in enumerate(run.state[a][THREADS]):
            if j == i or run.flags[j] & (FRESH | YIELDED):
                continue
            for inp in self.inputs(u):
                if inp[0] == "recv" and inp[1] == chan and self.fit(inp[4], values):
                    return j, inp
        return None

    def _deliver_local(self, run: _Run, a: int, i: int, sender_next: Thread, send_st: int,
                       beh: str, chan: Chan, values: tuple[Any, ...], j: int, inp: Any) -> _Run:
        veh = run.state[a]
        _, _, binds, spawn, c = inp
        u = veh[THREADS][j]
        new = list(veh[THREADS])
        self._receive(new, j, spawn, c, binds, values)
        new[i] = sender_next
        r = run.copy()
        r.flags[i] = FRESH | MOVED
        if spawn:
            r.flags.append(FRESH | MOVED)
        else:
            r.flags[j] = FRESH | MOVED
        r.labels.append(("send", a + 1, a + 1, beh, send_st, chan, values, c[0], u[1]))
        r.state = self._with(run.state, a, self._replace(veh, threads=tuple(new)))
        return r

    def _remote_peer(self, veh: Any, chan: Chan, addr: int) -> int | None:
        peer = dict(veh[PEERS]).get(chan)
        if peer is None or peer == addr or peer > self.n:
            return None
        return peer

    def _offer(self, run: _Run, a: int, i: int, beh: str, st: int, chan: Chan,
               values: tuple[Any, ...], peer: int) -> None:
        """Thread ``i`` blocks on an output to ``peer``: an offer, made the
        first time it blocks there (the peer of the names it carries is set)."""
        if run.flags[i] & FRESH:
            veh = run.state[a]
            run.labels.append(("offer", a + 1, peer, beh, st, chan, values))
            chans = _chans(values)
            if chans:
                run.state = self._with(run.state, a, self._replace(
                    veh, peers=_set_peers(veh[PEERS], chans, peer)))
        self._settle(run, i)

    def _send(self, run: _Run, a: int, i: int, t: Thread, st: int, op: Send
              ) -> list[_Run] | None:
        beh, _, frame = t
        chan = _val(frame, op.chan)
        if not isinstance(chan, Chan):
            self._settle(run, i)
            return None
        values = tuple(_val(frame, o) for o in op.args)
        if not run.flags[i] & FRESH:
            return None         # blocked already: its offer is out, or it waits locally
        got = self._local_receiver(run, a, i, chan, values)
        if got is not None:
            return [self._deliver_local(run, a, i, self.thread(beh, op.next, frame), st, beh,
                                        chan, values, *got)]
        peer = self._remote_peer(run.state[a], chan, a + 1)
        if peer is not None:
            self._offer(run, a, i, beh, st, chan, values, peer)
        else:
            self._settle(run, i)
        return None

    # ------------------------------------------------------------ inputs
    def _senders(self, run: _Run, a: int, i: int, chan: Any
                 ) -> tuple[list[tuple[int, int, int, Thread, tuple[Any, ...]]],
                            list[tuple[int, int, int, Thread, tuple[Any, ...]]]]:
        """Outputs waiting on ``chan`` for vehicle ``a``: (remote offers, local
        senders), each as (vehicle, thread index, send state, continuation, values)."""
        remote: list[tuple[int, int, int, Thread, tuple[Any, ...]]] = []
        local: list[tuple[int, int, int, Thread, tuple[Any, ...]]] = []
        for d, dv in enumerate(run.state):
            for k, u in enumerate(dv[THREADS]):
                if d == a and (k == i or run.flags[k] & (FRESH | YIELDED)):
                    continue
                if d != a and dv[READY][k]:
                    continue            # it has not run at its output yet: no offer is out
                for sst, cont, values in self._outputs_on(u, chan):
                    peer = self._remote_peer(dv, chan, d + 1)
                    if d != a and peer == a + 1:
                        remote.append((d, k, sst, cont, values))
                    elif d == a and peer is None:
                        local.append((d, k, sst, cont, values))
        return remote, local

    def _outputs_on(self, u: Thread, chan: Any) -> list[tuple[int, Thread, tuple[Any, ...]]]:
        beh, st, frame = u
        op = self.ops[beh][st]
        branches: tuple[int, ...] = (st,)
        if isinstance(op, Select):
            branches = op.branches
        out = []
        for b in branches:
            bop = self.ops[beh][b]
            if isinstance(bop, Send) and _val(frame, bop.chan) == chan:
                out.append((b, self.thread(beh, bop.next, frame),
                            tuple(_val(frame, o) for o in bop.args)))
        return out

    def _take(self, run: _Run, a: int, i: int, t: Thread, op: Recv, *, spawn: bool
              ) -> list[_Run] | None:
        """Thread ``i`` inputs on ``op``'s channel (``t`` is the input's own
        thread: a replicated guard's frame with ``spawn``): a waiting offer
        (each in turn), else a local sender, else the environment's answer.
        A replicated input takes every one waiting, each starting a copy."""
        beh, _, frame = t
        chan = _val(frame, op.chan)
        if not isinstance(chan, Chan):
            self._settle(run, i)
            return None
        cont = (beh, op.next, frame)
        remote, local = self._senders(run, a, i, chan)
        remote = [s for s in remote if self.fit(cont, s[4])]
        local = [s for s in local if self.fit(cont, s[4])]
        choices = remote or local[:1]
        if not choices:
            if run.answer is not None and run.answer[0] == chan:
                return [self._answered(run, a, i, t, op, spawn)]
            self._settle(run, i)
            return None
        out = []
        for d, k, sst, scont, values in choices:
            r = run.copy()
            veh = r.state[a]
            new = list(veh[THREADS])
            u = veh[THREADS][i]
            self._receive(new, i, spawn, cont, op.binds, values)
            s2 = list(r.state)
            if d == a:
                new[k] = scont
                r.flags[k] = FRESH | MOVED
                s2[a] = self._replace(veh, threads=tuple(new))
            else:
                dv = s2[d]
                dthreads = list(dv[THREADS])
                dthreads[k] = scont
                dready = list(dv[READY])
                dready[k] = 1               # its Taken wakes it in its next period
                chans = _chans(values)
                s2[d] = self._replace(dv, threads=tuple(dthreads),
                                      peers=_set_peers(dv[PEERS], chans, a + 1))
                s2[d] = s2[d][:READY] + (tuple(dready),)
                s2[a] = self._replace(veh, threads=tuple(new),
                                      peers=_set_peers(veh[PEERS], [chan] + chans, d + 1))
            sbeh = r.state[d][THREADS][k][0]
            r.labels.append(("send", d + 1, a + 1, sbeh, sst, chan, values, beh, u[1]))
            r.state = tuple(s2)
            if spawn:
                r.flags.append(FRESH | MOVED)
                r.flags[i] |= FRESH             # the replicator goes on taking
            else:
                r.flags[i] = FRESH | MOVED
            out.append(r)
        return out

    def _answered(self, run: _Run, a: int, i: int, t: Thread, op: Recv, spawn: bool) -> _Run:
        assert run.answer is not None
        _, values, lab = run.answer
        beh, _, frame = t
        cont = (beh, op.next, frame)
        r = run.copy()
        r.answer = None
        veh = r.state[a]
        if not self.fit(cont, values):
            r.labels.append(("discard", a + 1, lab[2], lab[3], values))
            self._settle(r, i)
            return r
        new = list(veh[THREADS])
        u = veh[THREADS][i]
        self._receive(new, i, spawn, cont, op.binds, values)
        r.labels.append(lab + (beh, u[1]))
        s2 = self._with(r.state, a, self._replace(veh, threads=tuple(new)))
        if spawn:
            r.flags.append(FRESH | MOVED)
            r.state = s2
        else:
            self._track(r, a, i, s2)
        return r

    # ------------------------------------------------------------ choice
    def _choice(self, run: _Run, a: int, i: int, t: Thread, op: Select) -> list[_Run] | None:
        """The first branch able to proceed commits (the runtime's order);
        else the thread blocks, offering its output branch the first time."""
        beh, st, frame = t
        veh = run.state[a]
        send_at = -1
        for b in op.branches:
            bop = self.ops[beh][b]
            if isinstance(bop, (Tau, Match)):
                steps = list(self.thread_steps(run.state, a, i, (beh, b, frame)))
                if isinstance(bop, Match) and steps and steps[0][0][5] is None:
                    continue
                out = []
                for lab, s2 in steps:
                    r = run.copy()
                    r.labels.append(lab)
                    self._track(r, a, i, s2)
                    out.append(r)
                return out
            if isinstance(bop, Recv):
                res = self._take(run.copy(), a, i, (beh, b, frame), bop, spawn=False)
                if res is not None:
                    return res
            elif isinstance(bop, SigIn):
                if bop.name in veh[LATCH]:
                    r = self._sigin(run, a, i, (beh, b, frame), bop, spawn=False)
                    r.labels[-1] = ("sigin", a + 1, beh, st, bop.name)
                    return [r]
            elif isinstance(bop, Send):
                chan = _val(frame, bop.chan)
                if isinstance(chan, Chan) and send_at < 0:
                    send_at = b
                    if run.flags[i] & FRESH:
                        values = tuple(_val(frame, o) for o in bop.args)
                        got = self._local_receiver(run, a, i, chan, values)
                        if got is not None:
                            return [self._deliver_local(
                                run, a, i, self.thread(beh, bop.next, frame), b, beh, chan,
                                values, *got)]
        if send_at >= 0:
            bop = self.ops[beh][send_at]
            assert isinstance(bop, Send)
            chan = _val(frame, bop.chan)
            peer = self._remote_peer(veh, chan, a + 1)
            if peer is not None:
                self._offer(run, a, i, beh, send_at, chan,
                            tuple(_val(frame, o) for o in bop.args), peer)
        self._settle(run, i)
        return None

    # ------------------------------------------------------------ timeouts
    def _timeouts(self, run: _Run, a: int) -> _Run | None:
        """After a long wait: every timer running since before this period
        fires, in creation order.  None if there is none."""
        r = run.copy()
        fired = False
        i = 0
        while i < len(r.state[a][THREADS]):
            if r.flags[i] & MOVED:
                i += 1
                continue
            veh = r.state[a]
            t = veh[THREADS][i]
            beh, st, frame = t
            op = self.ops[beh][st]
            if isinstance(op, After):
                (lab, s2), = self.thread_steps(r.state, a, i, t)
                r.labels.append(("timeout", a + 1, beh, st, op.seconds))
                self._track(r, a, i, s2)
                fired = True
            elif isinstance(op, Select):
                best = None
                for b in op.branches:
                    bop = self.ops[beh][b]
                    if isinstance(bop, After) and (best is None or bop.seconds < best.seconds):
                        best = bop
                if best is not None:
                    new = list(veh[THREADS])
                    new[i] = self.thread(beh, best.next, frame)
                    r.labels.append(("timeout", a + 1, beh, st, best.seconds))
                    self._track(r, a, i, self._with(r.state, a, self._replace(
                        veh, threads=tuple(new))))
                    fired = True
            elif isinstance(op, Replicate):
                for lab, s2 in self._tick(r.state, a, i, t, op):
                    r.labels.append(("timeout", a + 1, beh, st, lab[4]))
                    r.flags[i] |= MOVED
                    r.flags.append(FRESH | MOVED)
                    r.state = s2
                    fired = True
            i += 1
        return r if fired else None

    # ------------------------------------------------------------ 3. automaton
    def _automaton(self, run: _Run, a: int, first: bool = False,
                   signals_only: bool = False) -> Iterator[_Run]:
        """At most one transition fires: the first in (priority, source order)
        whose signal was sent this period and whose guard holds (a guard may
        hold or not); signals it did not take are dropped.  ``signals_only``:
        a transition without a signal is not a candidate (a role change's
        step)."""
        veh = run.state[a]
        auto, mode = veh[1], veh[2]
        sent = [run.labels[k][4] for k in run.signals]
        options: list[Any] = []
        definite = False
        if auto is not None and mode is not None:
            trs = self.m.table.automata[auto].modes[mode].transitions
            for tr in sorted(trs, key=lambda x: x.priority):
                if tr.signal is not None and tr.signal not in sent:
                    continue
                if tr.signal is None and signals_only:
                    continue
                if tr.signal is None and not self.may_fire(tr):
                    continue          # the instance assumes this guard never fires
                if tr.guard is None and not tr.guard_text:
                    options.append(tr)
                    definite = True
                    break
                if not first:
                    options.append(tr)
        if not definite:
            options.append(None)
        for tr in options:
            r = run.copy()
            if tr is not None:
                if tr.signal is not None:
                    k = next(k for k in r.signals if r.labels[k][4] == tr.signal)
                    r.labels[k] = r.labels[k][:5] + (tr,)
                else:
                    r.labels.append(("guard", a + 1, auto, mode, tr))
                r.state = self._with(r.state, a, self._apply(r.state[a], tr))
            yield r
