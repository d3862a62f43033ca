"""What one vehicle's threads may do before a candidate ample set is taken.

Partial-order reduction takes a set ``A`` of steps alone only when no step
*dependent* on ``A`` can happen before some step of ``A`` (condition C1).  For
the steps that touch one vehicle's own state — its automaton, its latched
signals, its leader register, a synchronisation of two of its threads on a
name only it holds, a service answer — the only dependent steps are other
steps of the same vehicle: other vehicles reach a vehicle only through
messages to its threads and broadcasts to its listeners, which commute with
all of these.  :func:`may_do` over-approximates what the vehicle's threads
(and the copies its replicated inputs may spawn) can execute in any run that
takes no step of ``A``:

* every thread not in ``A`` advances through its code; a communication is
  passed only when it could complete without ``A``: on a name the vehicle
  shares with others, always (they may do anything); on a *private* name
  (held by this vehicle's threads alone and never sent in any message they may
  send, see :attr:`picc.verify.model.Model.escapes`), only if another thread
  of the vehicle may reach the matching operation — threads in ``A`` stay
  where they are; a broadcast input when some thread may still broadcast; a
  service reply when the request is (or may be) made; a signal input when the
  signal is latched, or at all when the automaton may move;
* values are abstracted to the private names (kept) and *unknown* (anything
  else), matches take every arm: the search is over finitely many abstract
  threads and ends.

The result is the set of effects the vehicle may execute (signals sent and
taken, role changes, leader register reads and writes) and the private names
it may come to wait on; the caller tests it against what ``A`` depends on.
"""

from __future__ import annotations

from typing import Any

from picc.runtime.ir import (
    Bcast,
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
    SigOut,
    Tau,
)
from picc.runtime.values import Chan
from picc.verify.model import Model
from picc.verify.state import LATCH, SERV, THREADS, GState

UNKNOWN = "?"          # an abstract value: anything but a private name

Effect = tuple[Any, ...]


def private_names(model: Model, state: GState, a: int) -> frozenset[Chan]:
    """Names held by vehicle ``a``'s threads and by nothing else, which none of
    them may ever put in a message (so they stay the vehicle's own)."""
    veh = state[a]
    mine: set[Chan] = set()
    bad: set[Chan] = set()
    for beh, st, frame in veh[THREADS]:
        esc = model.escapes[beh][st]
        for k, v in enumerate(frame):
            if type(v) is Chan:
                mine.add(v)
                if k in esc:
                    bad.add(v)           # it may leave in a message
    if not mine:
        return frozenset()
    for sv in veh[SERV]:
        bad.update(x for x in sv[2] if type(x) is Chan)
    for d, other in enumerate(state):
        if d == a:
            continue
        for _, _, frame in other[THREADS]:
            for v in frame:
                if type(v) is Chan and v in mine:
                    bad.add(v)
        for sv in other[SERV]:
            if sv[1] in mine:
                bad.add(sv[1])
            bad.update(x for x in sv[2] if type(x) is Chan)
    return frozenset(mine - bad)


class FutureAnalysis:
    """:func:`may_do` with a cache keyed by the vehicle's abstract local state."""

    def __init__(self, model: Model) -> None:
        self.m = model
        self._cache: dict[tuple[Any, ...], tuple[frozenset[Effect], frozenset[Any]]] = {}

    def may_do(self, state: GState, a: int, excluded: frozenset[int], auto_frozen: bool,
               bcast_possible: bool, frozen: Any) -> tuple[frozenset[Effect], frozenset[Chan]]:
        """(effects, names waited on) of vehicle ``a`` in runs avoiding ``A``.

        ``excluded``: indices of the vehicle's threads whose every step is in
        ``A`` (they do not move); ``auto_frozen``: the automaton moves only by
        steps of ``A`` or by signals the threads send (so a signal input passes
        only if the signal is latched); ``frozen(thread)``: inert threads that
        never step.  Effects: ``("sigout", s)``, ``("sigin", s)``,
        ``("role",)``, ``("set_ldr",)``, ``("get_ldr",)``, ``("commit",)`` (a
        thread comes to a committed state); names: every private
        name some moving thread comes to an operation on.
        """
        veh = state[a]
        private = private_names(self.m, state, a)
        local: dict[Chan, int] = {}

        def abst(v: Any) -> Any:
            if type(v) is Chan and v in private:
                k = local.get(v)
                if k is None:
                    k = local[v] = len(local)
                return k
            return UNKNOWN

        starts = []
        for i, t in enumerate(veh[THREADS]):
            if i in excluded or frozen(t):
                continue
            starts.append((t[0], t[1], tuple(abst(v) for v in t[2])))
        replies = tuple(sorted(abst(sv[1]) for sv in veh[SERV] if type(sv[1]) is Chan))
        key = (tuple(sorted(starts, key=repr)), veh[LATCH], auto_frozen, bcast_possible,
               replies)
        hit = self._cache.get(key)
        if hit is None:
            effects, names = self._explore(starts, set(replies), veh[LATCH], auto_frozen,
                                           bcast_possible)
            hit = (frozenset(effects), frozenset(names))
            if len(self._cache) > 200_000:
                self._cache.clear()
            self._cache[key] = hit
        back = {k: c for c, k in local.items()}
        return hit[0], frozenset(back[k] for k in hit[1])

    def _explore(self, starts: list[tuple[str, int, tuple[Any, ...]]], replies: set[Any],
                 latch: tuple[str, ...], auto_frozen: bool, bcast_possible: bool
                 ) -> tuple[set[Effect], set[int]]:
        m = self.m
        seen: set[tuple[str, int, tuple[Any, ...]]] = set()
        nodes: list[tuple[str, int, tuple[Any, ...]]] = []
        blocked: list[tuple[str, int, tuple[Any, ...]]] = []
        effects: set[Effect] = set()
        names: set[int] = set()
        # nodes waiting at a private operation, by name and direction, with the count
        # of distinct nodes (a node is never its own partner)
        send_nodes: dict[Any, set[Any]] = {}
        recv_nodes: dict[Any, set[Any]] = {}

        committed = {b: m.info[b].committed for b in m.info}

        def add(beh: str, st: int, frame: tuple[Any, ...]) -> None:
            n = (beh, st, frame)
            if n not in seen:
                seen.add(n)
                nodes.append(n)
                if committed[beh][st]:
                    effects.add(("commit",))

        def val(frame: tuple[Any, ...], o: Any) -> Any:
            if isinstance(o, Lit):
                return UNKNOWN
            return frame[o] if o < len(frame) else UNKNOWN

        def bind(frame: tuple[Any, ...], slots: tuple[int, ...]) -> tuple[Any, ...]:
            f = list(frame)
            for s in slots:
                if s < len(f):
                    f[s] = UNKNOWN
            return tuple(f)

        def enter(beh: str, dname: str, args: tuple[Any, ...]) -> tuple[str, int, tuple[Any, ...]]:
            d = m.behaviors[beh].definitions[dname]
            frame = tuple(list(args[: len(d.slots)]) + [UNKNOWN] * (len(d.slots) - len(args)))
            return beh, d.entry, frame

        def partner(node: Any, chan: Any, want_send: bool) -> bool:
            """Some other node may reach the matching operation on ``chan``."""
            if chan == UNKNOWN:
                return True
            pool = send_nodes if want_send else recv_nodes
            return bool(pool.get(chan, set()) - {node})

        for s in starts:
            add(*s)
        effects.discard(("commit",))     # only threads that come to be committed count

        def size() -> tuple[int, ...]:
            return (len(seen), len(effects), len(replies),
                    sum(len(v) for v in send_nodes.values()),
                    sum(len(v) for v in recv_nodes.values()))

        changed = True
        while changed:
            before = size()
            work, blocked = nodes + blocked, []
            nodes.clear()
            for node in work:
                beh, st, frame = node
                op = m.behaviors[beh].states[st].op
                # register where it waits before deciding whether it passes
                if isinstance(op, Send):
                    c = val(frame, op.chan)
                    if c != UNKNOWN:
                        send_nodes.setdefault(c, set()).add(node)
                        names.add(c)
                elif isinstance(op, Recv):
                    c = val(frame, op.chan)
                    if c != UNKNOWN:
                        recv_nodes.setdefault(c, set()).add(node)
                        names.add(c)
                if not self._step(node, op, frame, beh, add, enter, val, bind, partner, replies,
                                  latch, auto_frozen, bcast_possible, effects, recv_nodes,
                                  names):
                    blocked.append(node)
            changed = size() != before
        return effects, names

    def _step(self, node: Any, op: Any, frame: tuple[Any, ...], beh: str, add: Any, enter: Any,
              val: Any, bind: Any, partner: Any, replies: set[Any], latch: tuple[str, ...],
              auto_frozen: bool, bcast_possible: bool, effects: set[Effect],
              recv_nodes: dict[Any, set[Any]], names: set[int]) -> bool:
        """Advance ``node`` past ``op`` if it may pass; False while it may not."""
        m = self.m
        if isinstance(op, (Tau, Bcast)):
            add(beh, op.next, frame)
        elif isinstance(op, Command):
            if op.name == "set_ldr":
                effects.add(("set_ldr",))
            add(beh, op.next, frame)
        elif isinstance(op, Query):
            if op.name == "get_ldr":
                effects.add(("get_ldr",))
            add(beh, op.next, bind(frame, op.binds))
        elif isinstance(op, Service):
            replies.add(val(frame, op.reply))
            add(beh, op.next, frame)
        elif isinstance(op, SigOut):
            effects.add(("sigout", op.name))
            add(beh, op.next, frame)
        elif isinstance(op, SigIn):
            if auto_frozen and op.name not in latch:
                return False
            effects.add(("sigin", op.name))
            add(beh, op.next, frame)
        elif isinstance(op, Fresh):
            add(beh, op.next, bind(frame, op.slots))
        elif isinstance(op, Fork):
            for b in op.branches:
                add(beh, b, frame)
        elif isinstance(op, Match):
            for _, t in op.arms:
                add(beh, t, frame)
            if op.default is not None:
                add(beh, op.default, frame)
        elif isinstance(op, Select):
            for b in op.branches:
                add(beh, b, frame)
        elif isinstance(op, Call):
            tbeh, tdef = op.target
            if tbeh != beh and tdef == tbeh:
                effects.add(("role",))
            add(*enter(tbeh, tdef, tuple(val(frame, o) for o in op.args)))
        elif isinstance(op, End):
            pass
        elif isinstance(op, Send):
            if not partner(node, val(frame, op.chan), False):
                return False
            add(beh, op.next, frame)
        elif isinstance(op, Recv):
            c = val(frame, op.chan)
            if not (c in replies or partner(node, c, True)):
                return False
            add(beh, op.next, bind(frame, op.binds))
        elif isinstance(op, BRecv):
            if not bcast_possible:
                return False
            add(beh, op.next, bind(frame, op.binds))
        elif isinstance(op, Replicate):
            if op.target is None:
                gbeh, gframe = beh, frame
            else:
                gbeh, gdef = op.target
                _, _, gframe = enter(gbeh, gdef, tuple(val(frame, o) for o in op.args))
            gop = m.behaviors[gbeh].states[op.guard].op
            gnode = (gbeh, op.guard, gframe)
            if isinstance(gop, Recv):
                c = val(gframe, gop.chan)
                if c != UNKNOWN:
                    recv_nodes.setdefault(c, set()).add(node)
                    names.add(c)
                if not (c in replies or partner(node, c, True)):
                    return False
                add(gbeh, gop.next, bind(gframe, gop.binds))
            elif isinstance(gop, BRecv):
                if not bcast_possible:
                    return False
                add(gbeh, gop.next, bind(gframe, gop.binds))
            elif isinstance(gop, SigIn):
                if auto_frozen and gop.name not in latch:
                    return False
                effects.add(("sigin", gop.name))
                add(gbeh, gop.next, gframe)
            else:
                add(*gnode)
            return False          # the listener itself stays, waiting for the next one
        return True
