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

from typing import Any, Final

from picc.runtime.ir import (
    BRecv,
    Lit,
    Recv,
    Replicate,
    SigIn,
)
from picc.runtime.values import Chan
from picc.verify.model import (
    K_AFTER,
    K_BCAST,
    K_BRECV,
    K_CALL,
    K_COMMAND,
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
    Model,
    op_kinds,
)
from picc.verify.state import JOIN, LATCH, LDR, ROLE, SERV, THREADS, GState

# imported classes and module containers as Final names: the compiled
# code reads them from C statics, not from the module's dictionary
_ChanT: Final = Chan
_LitT: Final = Lit


UNKNOWN: Final = -1     # an abstract value: anything but a private name (those are 0, 1, ...)


Effect = tuple[Any, ...]


def private_names(model: Model, state: GState, a: int) -> frozenset[Chan]:
    """Names held by vehicle ``a``'s threads and by nothing else, which none of
    them may ever put in a message (so they stay the vehicle's own)."""
    veh = state[a]
    mine: set[Chan] = set()
    bad: set[Chan] = set()
    threads: tuple[Any, ...] = veh[THREADS]
    for t in threads:
        beh: str = t[0]
        st: int = t[1]
        frame: tuple[Any, ...] = t[2]
        esc = model.escapes[beh][st]
        for k, v in enumerate(frame):
            if type(v) is _ChanT:
                mine.add(v)
                if k in esc:
                    bad.add(v)           # it may leave in a message
    if not mine:
        return frozenset()
    for sv in veh[SERV]:
        bad.update(x for x in sv[2] if type(x) is _ChanT)
    for d, other in enumerate(state):
        if d == a:
            continue
        for _, _, frame in other[THREADS]:
            for v in frame:
                if type(v) is _ChanT and v in mine:
                    bad.add(v)
        for sv in other[SERV]:
            if sv[1] in mine:
                bad.add(sv[1])
            bad.update(x for x in sv[2] if type(x) is _ChanT)
    return frozenset(mine - bad)


class FutureAnalysis:
    """:func:`may_do` with a cache keyed by the vehicle's abstract local state."""

    def __init__(self, model: Model) -> None:
        self.m = model
        self._cache: dict[tuple[Any, ...], tuple[frozenset[Effect], frozenset[Any]]] = {}
        # per behavior state: its operation and that operation's kind
        self.ops, self.kinds = op_kinds(model.behaviors)

    def may_do(self, state: GState, a: int, excluded: frozenset[int], auto_frozen: bool,
               bcast_possible: bool, frozen: Any, private: frozenset[Chan] | None = None
               ) -> tuple[frozenset[Effect], frozenset[Chan]]:
        """(effects, names waited on) of vehicle ``a`` in runs avoiding ``A``.

        ``excluded``: indices of the vehicle's threads whose every step is in
        ``A`` (they do not move); ``auto_frozen``: the automaton moves only by
        steps of ``A`` or by signals the threads send (so a signal input passes
        only if the signal is latched); ``frozen(thread)``: inert threads that
        never step.  Effects: ``("sigout", s)``, ``("sigin", s)``,
        ``("role",)``, ``("set_ldr",)``, ``("get_ldr",)``, ``("commit",)`` (a
        thread comes to a committed state); names: every private
        name some moving thread comes to an operation on.  ``private``: the
        vehicle's :func:`private_names`, when the caller knows them.
        """
        veh = state[a]
        if private is None:
            private = private_names(self.m, state, a)
        # (``frozen`` may be the table ``Semantics.frozen_at`` itself: no call per thread)
        frozen_at: dict[str, list[bool]] | None = frozen if isinstance(frozen, dict) else None
        local: dict[Chan, int] = {}
        starts: list[Node] = []
        threads: tuple[Any, ...] = veh[THREADS]
        for i in range(len(threads)):
            t = threads[i]
            if i in excluded:
                continue
            if frozen_at is not None:
                tb: str = t[0]
                ts: int = t[1]
                if frozen_at[tb][ts]:
                    continue
            elif frozen(t):
                continue
            fr: tuple[Any, ...] = t[2]
            if private:
                af: list[int] = []
                for v in fr:
                    if type(v) is _ChanT and v in private:
                        k = local.get(v)
                        if k is None:
                            k = local[v] = len(local)
                        af.append(k)
                    else:
                        af.append(UNKNOWN)
                starts.append((t[0], t[1], tuple(af)))
            else:
                starts.append((t[0], t[1], _unknowns(len(fr))))
        replies: tuple[int, ...] = ()
        if veh[SERV]:
            rl: list[int] = []
            for sv in veh[SERV]:
                if type(sv[1]) is _ChanT:
                    c = sv[1]
                    if c in private:
                        k = local.get(c)
                        if k is None:
                            k = local[c] = len(local)
                        rl.append(k)
                    else:
                        rl.append(UNKNOWN)
            rl.sort()
            replies = tuple(rl)
        # (the starts as a multiset: the run reads them as a set; any order
        # that is the same for equal multisets will do -- abstract values are
        # ints, UNKNOWN among them, so nodes compare as they are)
        if len(starts) > 1:
            starts.sort()
        key = (tuple(starts), veh[LATCH], auto_frozen, bcast_possible, replies)
        hit = self._cache.get(key)
        if hit is None:
            run = _AbstractRun(self.m, set(replies), veh[LATCH], auto_frozen, bcast_possible,
                               self.ops, self.kinds)
            run.explore(starts)
            hit = (frozenset(run.effects), frozenset(run.names))
            if len(self._cache) > 200_000:
                self._cache.clear()
            self._cache[key] = hit
        if not hit[1]:
            return hit[0], _NO_CHANS
        back = {k: c for c, k in local.items()}
        return hit[0], frozenset([back[k] for k in hit[1]])


_NO_CHANS: Final[frozenset[Chan]] = frozenset()
_UNKNOWNS: Final[list[tuple[int, ...]]] = []


def _unknowns(n: int) -> tuple[int, ...]:
    """A frame of ``n`` unknown values (one tuple per length)."""
    while len(_UNKNOWNS) <= n:
        _UNKNOWNS.append((UNKNOWN,) * len(_UNKNOWNS))
    return _UNKNOWNS[n]


Node = tuple[str, int, tuple[Any, ...]]         # (behavior, state, abstract frame)


class _AbstractRun:
    """One abstract run of a vehicle's threads (see the module doc)."""

    def __init__(self, model: Model, replies: set[Any], latch: tuple[str, ...],
                 auto_frozen: bool, bcast_possible: bool,
                 ops: dict[str, list[Any]] | None = None,
                 kinds: dict[str, list[int]] | None = None) -> None:
        self.m = model
        if ops is None or kinds is None:
            ops, kinds = op_kinds(model.behaviors)
        self.ops = ops
        self.kinds = kinds
        self.replies = replies              # reply names the environment may answer on
        self.latch = latch
        self.auto_frozen = auto_frozen
        self.bcast_possible = bcast_possible
        self.seen: set[Node] = set()
        self.fresh: list[Node] = []          # nodes added, not looked at yet
        self.effects: set[Effect] = set()
        self.names: set[int] = set()         # private names some node comes to use
        # nodes at an output / input on each private name (a node is never its
        # own partner)
        self.senders: dict[Any, set[Node]] = {}
        self.receivers: dict[Any, set[Node]] = {}

    def explore(self, starts: list[Node]) -> None:
        for n in starts:
            self.add(n[0], n[1], n[2])
        self.effects.discard(("commit",))    # only threads that come to be committed count
        # a least fixpoint (every set only grows, and whether a node may pass
        # only depends on them growing): each round steps the nodes waiting
        # so far once and every node added meanwhile, until a round adds nothing
        waiting: list[Node] = []
        while True:
            before = self._size()
            work, waiting = self.fresh + waiting, []
            self.fresh = []
            k = 0
            while k < len(work):
                node = work[k]
                k += 1
                if not self.step(node):
                    waiting.append(node)
                if self.fresh:
                    work.extend(self.fresh)
                    self.fresh = []
            if self._size() == before:
                return

    def _size(self) -> tuple[int, ...]:
        return (len(self.seen), len(self.effects), len(self.replies),
                sum(len(v) for v in self.senders.values()),
                sum(len(v) for v in self.receivers.values()))

    # ---------------------------------------------------------------- helpers
    def add(self, beh: str, st: int, frame: tuple[Any, ...]) -> None:
        n = (beh, st, frame)
        seen = self.seen
        before = len(seen)
        seen.add(n)                  # (hashed once: added if it grew)
        if len(seen) != before:
            self.fresh.append(n)
            if self.m.info[beh].committed[st]:
                self.effects.add(("commit",))

    @staticmethod
    def val(frame: tuple[Any, ...], o: Any) -> Any:
        if type(o) is int:
            # a slot (typed: a native comparison and index)
            k: int = o
            return frame[k] if k < len(frame) else UNKNOWN
        if isinstance(o, _LitT):
            return UNKNOWN
        return frame[o] if o < len(frame) else UNKNOWN

    @staticmethod
    def bind(frame: tuple[Any, ...], slots: tuple[int, ...]) -> tuple[Any, ...]:
        f = list(frame)
        for s in slots:
            if s < len(f):
                f[s] = UNKNOWN
        return tuple(f)

    def enter(self, beh: str, dname: str, args: tuple[Any, ...]) -> Node:
        d = self.m.behaviors[beh].definitions[dname]
        frame = tuple(list(args[: len(d.slots)]) + [UNKNOWN] * (len(d.slots) - len(args)))
        return beh, d.entry, frame

    def waits(self, pool: dict[Any, set[Node]], chan: Any, node: Node) -> None:
        if chan != UNKNOWN:
            pool.setdefault(chan, set()).add(node)
            self.names.add(chan)

    def partner(self, pool: dict[Any, set[Node]], chan: Any, node: Node) -> bool:
        """Some other node may reach the matching operation on ``chan``."""
        if chan == UNKNOWN:
            return True
        nodes = pool.get(chan)
        return nodes is not None and (len(nodes) > 1 or (len(nodes) == 1 and node not in nodes))

    def signal_in(self, name: str) -> bool:
        if self.auto_frozen and name not in self.latch:
            return False
        self.effects.add(("sigin", name))
        return True

    # ------------------------------------------------------------------- step
    def step(self, node: Node) -> bool:
        """Advance ``node`` past its operation if it may pass; False while it
        may not (a replicated input always waits on, for the next copy)."""
        beh, st, frame = node
        op = self.ops[beh][st]
        kind = self.kinds[beh][st]
        if kind == K_TAU or kind == K_BCAST or kind == K_AFTER:
            # a delay may end at any time (the verifier explores time untimed)
            self.add(beh, op.next, frame)
        elif kind == K_COMMAND:
            if op.name == "set_ldr":
                self.effects.add(("set_ldr",))
            self.add(beh, op.next, frame)
        elif kind == K_QUERY:
            if op.name == "get_ldr":
                self.effects.add(("get_ldr",))
            self.add(beh, op.next, self.bind(frame, op.binds))
        elif kind == K_SERVICE:
            self.replies.add(self.val(frame, op.reply))
            self.add(beh, op.next, frame)
        elif kind == K_SIGOUT:
            self.effects.add(("sigout", op.name))
            self.add(beh, op.next, frame)
        elif kind == K_SIGIN:
            if not self.signal_in(op.name):
                return False
            self.add(beh, op.next, frame)
        elif kind == K_FRESH:
            self.add(beh, op.next, self.bind(frame, op.slots))
        elif kind == K_FORK or kind == K_SELECT:
            for b in op.branches:
                self.add(beh, b, frame)
        elif kind == K_MATCH:
            for _, t in op.arms:
                self.add(beh, t, frame)
            if op.default is not None:
                self.add(beh, op.default, frame)
        elif kind == K_CALL:
            tbeh, tdef = op.target
            if tbeh != beh and tdef == tbeh:
                self.effects.add(("role",))
            n = self.enter(tbeh, tdef, tuple([self.val(frame, o) for o in op.args]))
            self.add(n[0], n[1], n[2])
        elif kind == K_SEND:
            c = self.val(frame, op.chan)
            self.waits(self.senders, c, node)
            if not self.partner(self.receivers, c, node):
                return False
            self.add(beh, op.next, frame)
        elif kind == K_RECV:
            c = self.val(frame, op.chan)
            self.waits(self.receivers, c, node)
            if not (c in self.replies or self.partner(self.senders, c, node)):
                return False
            self.add(beh, op.next, self.bind(frame, op.binds))
        elif kind == K_BRECV:
            if not self.bcast_possible:
                return False
            self.add(beh, op.next, self.bind(frame, op.binds))
        elif kind == K_REPLICATE:
            self._replicate(node, op, frame)
            return False
        return True

    def _replicate(self, node: Node, op: Replicate, frame: tuple[Any, ...]) -> None:
        """Spawn the copy a replicated input may start, if its input may pass."""
        beh = node[0]
        if op.target is None:
            gbeh, gframe = beh, frame
        else:
            gbeh, gdef = op.target
            _, _, gframe = self.enter(gbeh, gdef, tuple(self.val(frame, o) for o in op.args))
        gop = self.m.behaviors[gbeh].states[op.guard].op
        if isinstance(gop, Recv):
            c = self.val(gframe, gop.chan)
            self.waits(self.receivers, c, node)
            if c in self.replies or self.partner(self.senders, c, node):
                self.add(gbeh, gop.next, self.bind(gframe, gop.binds))
        elif isinstance(gop, BRecv):
            if self.bcast_possible:
                self.add(gbeh, gop.next, self.bind(gframe, gop.binds))
        elif isinstance(gop, SigIn):
            if self.signal_in(gop.name):
                self.add(gbeh, gop.next, gframe)
        else:
            self.add(gbeh, op.guard, gframe)


def crash_absorbs(state: GState, a: int, steps: list[tuple[Any, GState]]) -> bool:
    """With ``--faults crash``: whether a crash of vehicle ``a`` *absorbs*
    every step of the candidate ample set ``steps`` (all of them steps of
    ``a``): each changes only what a crash wipes (threads, automaton, mode and
    its variables, latched signals, pending requests, and peer entries and
    name counters, which the canonical form drops for a vehicle holding no
    names), so that crashing after the step reaches the state crashing before
    it does.

    A crash of ``a`` is dependent on every step of ``a`` (it disables them),
    so an ample set of ``a``'s steps without it breaks condition C1; but when
    ``crash(step(s)) == crash(s)``, a run that crashes ``a`` first is matched,
    state for state after the crash, by one that takes the step and then
    crashes ``a`` — the reduced graph still reaches every state the full one
    does after the crash, and nothing observable happened at the step (it is
    invisible).  A crash of another vehicle touches none of ``a``'s state and
    commutes with these steps, so it needs nothing.  A step that also moves
    another vehicle (a message between two vehicles), or changes ``a``'s role,
    leader register or join pick (which a crashed vehicle keeps), is not
    absorbed: the state is then expanded by another set or fully."""
    veh = state[a]
    for _, s2 in steps:
        v2 = s2[a]
        if (v2[ROLE] != veh[ROLE] or v2[LDR] != veh[LDR] or v2[JOIN] != veh[JOIN]
                or any(s2[d] is not state[d] and s2[d] != state[d]
                       for d in range(len(state)) if d != a)):
            return False
    return True
