"""Depth-first exploration of the closed system with canonical states,
symmetry reduction and partial-order reduction; property checking on the fly.

Reductions (each can be switched off, for measurement and cross-checks):

* **canonical states** — fresh names renamed by first occurrence, frames
  cleared of dead slots, threads sorted (:func:`picc.verify.state.canonical`);
* **symmetry** — vehicles that started in the same role are interchangeable;
  a state is stored as the representative of its orbit (sound because the
  transition rules never read an address except through the state, and every
  property is invariant under such permutations);
* **partial-order reduction** — *inert* threads (only stateless commands
  forever, e.g. ``Leader = 'drive . Leader``) never take a step: their steps
  commute with every other step and no property observes them.  A state is
  expanded by one invisible ample set alone when there is one: a step of one
  thread that touches only itself, a synchronisation on a channel only its two
  partners hold (or into a replicated input, whose copies commute), the
  answer to a service request only its thread waits for, every
  synchronisation on a name private to one vehicle, or a vehicle's own steps
  (automaton moves, signals, the leader register) — the last two when nothing
  the vehicle's other threads may do first depends on them
  (:mod:`picc.verify.por`).  Unless one of its successors is on the
  depth-first stack: the state is then expanded fully (the cycle proviso).
"""

from __future__ import annotations

import gc
import os
import resource
import struct
import time
from array import array
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from picc.runtime.ir import (
    Bcast,
    Command,
    Query,
    Recv,
    Replicate,
    Select,
    Send,
    SigIn,
    SigOut,
)
from picc.runtime.values import Chan
from picc.verify.deadwait import DeadChoices
from picc.verify.model import STATEFUL_COMMANDS, Model
from picc.verify.por import FutureAnalysis, crash_absorbs
from picc.verify.properties import (
    Property,
    blocked_threads,
    orphans_in,
)
from picc.verify.state import (
    AUTO,
    JOIN,
    LATCH,
    MODE,
    PEERS,
    SERV,
    THREADS,
    Canon,
    Context,
    GState,
    canonical,
)
from picc.verify.step import IN_PLACE, JOIN_SERVICES, STUTTER, Label, Semantics

# imported classes and module containers as Final names: the compiled
# code reads them from C statics, not from the module's dictionary
_ChanT: Final = Chan
_SendT: Final = Send
_RecvT: Final = Recv
_ReplicateT: Final = Replicate
_SigOutT: Final = SigOut
_SigInT: Final = SigIn
_QueryT: Final = Query
_CommandT: Final = Command
_STATEFUL: Final = STATEFUL_COMMANDS
_JOIN_SERVICES: Final = JOIN_SERVICES


# a successor: (label, key, canonical form, position of the vehicle that moved, context)
Succ = tuple[Label, tuple[int, ...], GState, int, "Context | None"]


def default_memory_mb() -> int:
    """The default memory bound: half the machine's memory, and no more than
    80 % of what is available when the run starts (the machine may be shared)."""
    total = avail = 0
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // (1 << 20)
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) // 1024
    except (OSError, ValueError):
        pass
    bounds = [b for b in (total // 2, avail * 4 // 5) if b > 0]
    return max(256, min(bounds)) if bounds else 4096


def rss_mb() -> float:
    """The process's resident memory now (peak where /proc is missing)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / (1 << 20)
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@dataclass
class Progress:
    states: int
    states_per_s: float
    depth: int
    rss_mb: float


@dataclass
class Options:
    symmetry: bool = True
    por: bool = True
    max_states: int = 2_000_000
    services: str = "rule"
    max_memory_mb: int | None = None            # None: default_memory_mb()
    progress: Callable[[Progress], None] | None = None
    check_every: int = 1024                     # new states between memory/progress checks
    faults: frozenset[str] = frozenset()        # "loss", "crash" (docs/verifier.md)
    progress_every_s: float = 0.5
    incremental: bool = True                    # False: the plain canonical() (a reference)
    schedule: str = "interleaving"              # or "periodic" (picc.verify.periodic)
    dead_choices: bool = True                   # (with por) picc.verify.deadwait


@dataclass
class Violation:
    prop: Property
    state: int                         # index of the (canonical) state
    step: Label | None = None          # the offending last step, when it is one
    reason: str = ""
    path: list[GState] | None = None   # a shortest path to it, when one was searched


@dataclass
class Result:
    states: int = 0
    transitions: int = 0
    seconds: float = 0.0
    max_rss_mb: float = 0.0
    complete: bool = True
    stopped: bool = False              # stopped once every property had a counterexample
    limit: str = ""                    # "states" or "memory": the bound that stopped it
    rejected: int = 0                  # messages inputs refused (kinds), over the exploration
    verdicts: dict[str, Violation | None] = field(default_factory=dict)
    unknown: set[str] = field(default_factory=set)
    parents: Sequence[int] = field(default_factory=list)     # per state: its DFS parent
    store: Sequence[GState] = field(default_factory=list)     # per state, by index
    violations_extra: dict[str, Violation] = field(default_factory=dict)

    def path(self, index: int) -> list[int]:
        out = []
        while index >= 0:
            out.append(index)
            index = self.parents[index]
        return out[::-1]


_NO_NAMES: Final[frozenset[Chan]] = frozenset()


class Facts:
    """What the partial-order reduction asks of one vehicle value, computed
    once per value (the explorer remembers it by identity): which names its
    threads hold and how many of them hold each, which of those may leave in a
    message, are held at a choice or appear in pending service requests;
    whether a thread may yet broadcast; how many threads are committed and how
    many wait on broadcast inputs."""

    __slots__ = ("blocked", "bready", "committed", "escaping", "holds", "may_bcast", "own",
                 "sel_held", "serv_args", "serv_reply", "touch")

    def __init__(self, ex: Explorer, veh: Any) -> None:
        holds: dict[Chan, int] = {}
        escaping: set[Chan] = set()
        sel_held: set[Chan] = set()
        tfacts = ex.thread_facts
        may_bcast = False
        bready = committed = 0
        threads: tuple[Any, ...] = veh[THREADS]
        t: tuple[str, int, tuple[Any, ...]]         # (its fields unboxed)
        for t in threads:
            frame: tuple[Any, ...] = t[2]
            beh: str = t[0]
            st: int = t[1]
            esc, at_select, bc, br, cm = tfacts[beh][st]
            mine: set[Chan] | None = None      # (made only for a frame with names)
            for k in range(len(frame)):
                v = frame[k]
                if type(v) is _ChanT:
                    if mine is None:
                        mine = set()
                    mine.add(v)
                    if k in esc:
                        escaping.add(v)
            if mine is not None:
                for c in mine:
                    holds[c] = holds.get(c, 0) + 1
                if at_select:
                    sel_held.update(mine)
            may_bcast = may_bcast or bc
            bready += br
            committed += cm
        self.holds = holds
        self.escaping = frozenset(escaping) if escaping else _NO_NAMES
        self.sel_held = frozenset(sel_held) if sel_held else _NO_NAMES
        if veh[SERV]:
            self.serv_reply = frozenset(sv[1] for sv in veh[SERV] if type(sv[1]) is _ChanT)
            self.serv_args = frozenset(x for sv in veh[SERV] for x in sv[2] if type(x) is _ChanT)
            # held at a choice or in a pending request: no synchronisation on it is independent
            self.blocked = self.sel_held | self.serv_reply | self.serv_args
            # every name its threads hold or its requests carry or await an answer on
            held = frozenset(holds) if holds else _NO_NAMES
            self.touch = held | self.serv_reply | self.serv_args
        else:
            self.serv_reply = self.serv_args = _NO_NAMES
            self.blocked = self.sel_held
            held = self.touch = frozenset(holds) if holds else _NO_NAMES
        # the names its threads hold that none may put in a message and no
        # request of its own carries: private unless another vehicle has them
        self.own = (held.difference(self.escaping, self.serv_args)
                    if held and (escaping or veh[SERV]) else held)
        self.may_bcast = may_bcast
        self.bready = bready
        self.committed = committed


# what vehicle_ample's threads are at (:class:`_VehiclePlan`)
_SIGOUT: Final = 0
_SIGIN: Final = 1
_GET_LDR: Final = 2
_COMMAND: Final = 3


class _VehiclePlan:
    """What :meth:`Explorer.vehicle_ample` reads of one vehicle value alone:
    the names some but not all of whose operations are outputs, with those
    threads (its private synchronisations' candidates); whether the automaton
    may move by itself (guards), what those moves emit and whether they read
    the leader register; and the threads at a signal, the leader register or
    a stateful command worth asking about, in order."""

    __slots__ = ("guard_emits", "guards", "guards_read_ldr", "own", "syncs", "veh")

    def __init__(self, veh: Any) -> None:
        self.veh = veh
        self.syncs: list[tuple[Chan, list[int], list[int]]] = []
        self.guards = False
        self.guard_emits: frozenset[str] = frozenset()
        self.guards_read_ldr = False
        # (thread index, kind, signal or operation name, what firing it emits,
        # whether that reads the leader register)
        self.own: list[tuple[int, int, str, frozenset[str], bool]] = []


class Explorer:
    def __init__(self, model: Model, sem: Semantics, props: list[Property], opts: Options) -> None:
        self.m = model
        self.sem = sem
        self.props = props
        self.opts = opts
        roles = [v.role for v in sem.inst.vehicles]
        self.classes: list[list[int]] = []
        if opts.symmetry:
            groups: dict[tuple[str, int | None], list[int]] = {}
            for i, v in enumerate(sem.inst.vehicles):
                groups.setdefault((v.role, v.leader), []).append(i)
            self.classes = [g for g in groups.values() if len(g) > 1]
        self.roles = tuple(roles)
        self.crash = "crash" in opts.faults
        # the vehicle-level reduction assumes properties blind to modes and registers
        self.vehicle_por = all(p.kind != "invariant" or p.name == "exclusive_cooperation"
                               for p in props) and all(
            p.kind != "eventually" or p.name == "joiners_become_followers" for p in props)
        self.broadcasts = any(isinstance(st.op, Bcast) for bt in model.behaviors.values()
                              for st in bt.states)
        self.future = FutureAnalysis(model)
        # per behavior state, what Facts reads of a thread there: the frame
        # slots whose names may leave in a message, whether it is a choice,
        # whether the thread may yet broadcast (and is not frozen), how many
        # broadcast inputs it waits on, whether it is committed
        self.thread_facts: dict[str, list[tuple[frozenset[int], bool, bool, int, int]]] = {
            b: [(model.escapes[b][st], isinstance(op, Select),
                 bool(model.bcasts[b][st]) and not sem.frozen_at[b][st], sem.brecv_at[b][st],
                 1 if model.info[b].committed[st] else 0)
                for st, op in enumerate(ops)]
            for b, ops in sem.ops.items()}
        # a choice no other thread can ever answer takes its timeout alone
        self.dead_choices: DeadChoices | None = DeadChoices(model) if opts.dead_choices else None
        self.watch_commits = any(p.name == "exclusive_cooperation" for p in props)
        self._reads_ldr: dict[str, bool] = {}
        self._bcast_last: tuple[GState | None, bool] = (None, False)
        # per vehicle-wise invariant: [vehicles tested so far, those that failed]
        self._vholds: dict[str, list[Any]] = {}
        self._local: dict[tuple[int, int, int], tuple[Any, Any]] = {}
        # _send_steps: the vehicle a thread's output goes to, and the steps
        self._peer_of: dict[tuple[int, int, int], tuple[Any, int]] = {}
        self._sends: dict[tuple[int, int, int, int], tuple[Any, Any, int, list[Any]]] = {}
        self._vcounts: dict[int, tuple[Any, int, int]] = {}       # _counts
        self._plans: dict[int, tuple[Any, list[tuple[int, Any, bool]]]] = {}
        self._vplans: dict[int, _VehiclePlan] = {}
        self._facts: dict[int, tuple[Any, Facts]] = {}
        self._may: dict[tuple[Any, ...], tuple[Any, Any]] = {}
        self._sfacts: tuple[GState | None, list[Facts]] = (None, [])
        # the state being expanded and its key (the ids of its interned
        # vehicles), and the facts per vehicle id: state_facts of that state
        # indexes a list instead of looking each vehicle up
        self._kstate: GState | None = None
        self._key: tuple[int, ...] = ()
        self._vfacts: list[Facts | None] = []
        self._vid_plans: list[tuple[Any, list[tuple[int, Any, bool]]] | None] = []
        self._vid_vplans: list[_VehiclePlan | None] = []
        self._private: tuple[GState | None, dict[int, frozenset[Chan]]] = (None, {})
        self._canon_memo = Canon(self.classes)
        # a schedule that runs threads in creation order keeps their order
        # (picc.verify.periodic); the incremental form sorts them
        self.ordered = getattr(sem, "ordered_threads", False)
        self._canon: Callable[..., tuple[tuple[int, ...], GState]] = (
            self._canon_memo if opts.incremental and not self.ordered else self._canon_reference)

    _FACTS_MAX: Final = 1 << 18

    def facts(self, veh: Any) -> Facts:
        """:class:`Facts` of a vehicle (remembered by identity, the object kept)."""
        hit = self._facts.get(id(veh))
        if hit is not None and hit[0] is veh:
            return hit[1]
        f = Facts(self, veh)
        if len(self._facts) > self._FACTS_MAX:
            self._facts.clear()
            self._vfacts.clear()
        self._facts[id(veh)] = (veh, f)
        return f

    def state_facts(self, state: GState) -> list[Facts]:
        """:class:`Facts` of every vehicle of ``state`` (remembered for the last state)."""
        last = self._sfacts
        if last[0] is state:
            return last[1]
        fs = []
        if state is self._kstate:
            # its vehicles are the interned ones numbered by the key
            vf = self._vfacts
            for p, vid in enumerate(self._key):
                f = vf[vid] if vid < len(vf) else None
                if f is None:
                    f = self.facts(state[p])        # (which may clear vf)
                    while len(vf) <= vid:
                        vf.append(None)
                    vf[vid] = f
                fs.append(f)
        else:
            memo = self._facts
            for v in state:
                hit = memo.get(id(v))
                fs.append(hit[1] if hit is not None and hit[0] is v else self.facts(v))
        self._sfacts = (state, fs)
        return fs

    def private_names(self, state: GState, a: int) -> frozenset[Chan]:
        """:func:`picc.verify.por.private_names` from the vehicles' facts."""
        memo = self._private
        if memo[0] is not state:
            memo = self._private = (state, {})
        hit = memo[1].get(a)
        if hit is not None:
            return hit
        fs = self.state_facts(state)
        # the vehicle's own names (Facts.own) that no other vehicle's thread
        # holds and no request elsewhere carries or awaits an answer on (set
        # operations on the names' stored hashes: none is hashed again)
        out = fs[a].own
        if out:
            for d, g in enumerate(fs):
                if d != a and g.touch and not out.isdisjoint(g.touch):
                    out = out - g.touch
                    if not out:
                        break
        memo[1][a] = out
        return out

    _COUNTS_MAX: Final = 1 << 14

    def _counts(self, veh: Any) -> tuple[int, int]:
        """(committed threads, threads waiting on broadcast inputs) of a
        vehicle after a step (:func:`~picc.verify.properties.committed_count`,
        and the broadcast inputs its threads wait on),
        remembered per vehicle object (kept in the entry): the steps the
        explorer remembers give the same objects again."""
        hit = self._vcounts.get(id(veh))
        if hit is not None and hit[0] is veh:
            return hit[1], hit[2]
        tfacts = self.thread_facts
        c = b = 0
        threads: tuple[Any, ...] = veh[THREADS]
        t: tuple[str, int, tuple[Any, ...]]         # (its fields unboxed)
        for t in threads:
            beh: str = t[0]
            st: int = t[1]
            tf = tfacts[beh][st]
            c += tf[4]
            b += tf[3]
        if len(self._vcounts) > self._COUNTS_MAX:
            self._vcounts.clear()
        self._vcounts[id(veh)] = (veh, c, b)
        return c, b

    def canon(self, s: GState) -> GState:
        return self._canon(s)[1]

    def _canon_reference(self, s: GState, moved: list[int] | None = None
                         ) -> tuple[tuple[int, ...], GState]:
        c = canonical(s, self.classes, moved, self.ordered)
        pairs = [self._canon_memo.intern(v) for v in c]
        return tuple(k for _, k in pairs), tuple(v for v, _ in pairs)

    def canon_moved(self, lab: Label, s: GState) -> tuple[tuple[int, ...], GState, int]:
        """The key and canonical form of ``s`` reached by step ``lab``, and the
        position there of the vehicle that moved (a receiver, for a message)."""
        who = [(lab[2] if lab[0] == "send" else lab[1]) - 1]
        key, c = self._canon(s, who)
        return key, c, who[0]

    def _successor(self, lab: Label, s: GState, parent: GState, pkey: tuple[int, ...],
                   pctx: Context | None) -> Succ:
        """:meth:`canon_moved` of ``s``, a successor of the stored state
        ``parent`` (key ``pkey``), and the context its own successors are
        canonicalised from (:meth:`Canon.derive`; None for the reference)."""
        who = [(lab[2] if lab[0] == "send" else lab[1]) - 1]
        if pctx is None:
            key, c = self._canon(s, who)
            return lab, key, c, who[0], None
        key, c, ctx = self._canon_memo.derive(s, parent, pkey, pctx, who)
        return lab, key, c, who[0], ctx

    # ------------------------------------------------------------ POR
    def ample(self, state: GState, first: int = 0) -> list[tuple[Label, GState]] | None:
        """An invisible set of steps independent of every other step — of one
        thread, one private synchronisation, or one vehicle's own state — or
        None.  Vehicle ``first`` (position) is tried first: going on with the
        vehicle that moved last keeps a vehicle's work together, as a control
        period does, which symmetry's reordering of vehicles would scatter."""
        # (the methods called on self, not through local names: those would
        # make bound method objects and call them generically)
        own = self.vehicle_por
        crash = self.crash
        steps = self._thread_ample(state, first)
        if steps is None:
            steps = self.vehicle_ample(state, first, own)
        if steps and (not crash or crash_absorbs(state, first, steps)):
            return steps
        for a in range(len(state)):
            if a == first:
                continue
            steps = self._thread_ample(state, a)
            if steps is None:
                steps = self.vehicle_ample(state, a, own)
            if steps and (not crash or crash_absorbs(state, a, steps)):
                return steps
        return None

    def _thread_ample(self, state: GState, a: int) -> list[tuple[Label, GState]] | None:
        veh = state[a]
        if state is self._kstate:
            # (per vehicle id, as state_facts)
            vp = self._vid_plans
            vid = self._key[a]
            hit = vp[vid] if vid < len(vp) else None
            if hit is None:
                hit = self._plan(veh)               # (which may clear vp)
                while len(vp) <= vid:
                    vp.append(None)
                vp[vid] = hit
            plan = hit
        else:
            got = self._plans.get(id(veh))
            plan = got if got is not None and got[0] is veh else self._plan(veh)
        dead = self.dead_choices
        for i, t, is_local in plan[1]:
            if is_local or dead is not None and dead.dead(state, a, i, t):
                local = self._local_steps(state, a, i, t)
                if local is None:
                    continue
                moves, check_commit, check_bcast = local
                if check_commit and not self._no_other_commit(state, a, i):
                    continue
                if check_bcast and self._bcast_possible(state):
                    continue
                out = []
                for lab, v2 in moves:
                    s2 = list(state)
                    s2[a] = v2
                    out.append((lab, tuple(s2)))
                return out
            if self.sync_candidate(state, a, i, t):
                steps = self._send_steps(state, a, i, t)
                if len(steps) != 1:
                    continue
                lab = steps[0][0]
                if lab[0] != "send":
                    continue
                if (self._holders(state, t) > 2 and not isinstance(
                        self.m.behaviors[lab[7]].states[lab[8]].op, _ReplicateT)):
                    continue
                # names it hands over must be its own: the peer tables it
                # rewrites for them are read by no other thread's output
                if any(self.holders(state, c) > 1 for c in lab[6] if type(c) is _ChanT):
                    continue
                if steps and self._invisible(state, steps, (a, i)):
                    return steps
        return None

    _LOCAL_MAX: Final = 1 << 17

    def _send_steps(self, state: GState, a: int, i: int, t: Any) -> list[tuple[Label, GState]]:
        """``sem.thread_steps`` of thread ``i`` of vehicle ``a``, at an output:
        a function of that vehicle and of the one its peer table routes the
        channel to (``takers``), remembered per pair of vehicle objects (kept
        in the entry) with the messages the inputs refused on the way, which
        are counted again on every hit as they were at every call."""
        veh = state[a]
        pk = (id(veh), a, i)
        hit = self._peer_of.get(pk)
        if hit is None or hit[0] is not veh:
            beh: str = t[0]
            st: int = t[1]
            frame: tuple[Any, ...] = t[2]
            chan = frame[self.sem.ops[beh][st].chan]
            peer = dict(veh[PEERS]).get(chan)
            d = peer - 1 if peer is not None and peer != a + 1 and peer <= len(state) else -1
            if len(self._peer_of) > self._LOCAL_MAX:
                self._peer_of.clear()
            hit = self._peer_of[pk] = (veh, d)
        d = hit[1]
        other = state[d] if d >= 0 else None
        sk = (id(veh), a, i, id(other))
        memo = self._sends.get(sk)
        sem = self.sem
        if memo is None or memo[0] is not veh or memo[1] is not other:
            before = sem.rejected
            moves = []
            for lab, s2 in sem.thread_steps(state, a, i, t):
                moves.append((lab, [(p, s2[p]) for p in range(len(s2)) if s2[p] is not state[p]]))
            if len(self._sends) > self._LOCAL_MAX:
                self._sends.clear()
            memo = self._sends[sk] = (veh, other, sem.rejected - before, moves)
        else:
            sem.rejected += memo[2]
        out = []
        for lab, changes in memo[3]:
            ns = list(state)
            for p, v in changes:
                ns[p] = v
            out.append((lab, tuple(ns)))
        return out

    def _plan(self, veh: Any) -> tuple[Any, list[tuple[int, Any, bool]]]:
        """The threads of ``veh`` that :meth:`_thread_ample` looks at, in order:
        (index, thread, at a local-only operation) for the threads that are
        not frozen and are at a local-only operation, an output or a choice
        that may be dead (:mod:`picc.verify.deadwait`).
        Remembered per vehicle object (kept in the entry)."""
        sem = self.sem
        out = []
        threads: tuple[Any, ...] = veh[THREADS]
        for i, t in enumerate(threads):
            beh: str = t[0]
            st: int = t[1]
            if sem.frozen_at[beh][st]:
                continue
            if sem.local_at[beh][st]:
                out.append((i, t, True))
            elif isinstance(sem.ops[beh][st], _SendT) or (
                    self.dead_choices is not None and self.dead_choices.candidate(t)):
                out.append((i, t, False))
        if len(self._plans) > self._LOCAL_MAX:
            self._plans.clear()
            self._vid_plans.clear()
        plan = self._plans[id(veh)] = (veh, out)
        return plan

    def _local_steps(self, state: GState, a: int, i: int, t: Any
                     ) -> tuple[list[tuple[Label, Any]], bool, bool] | None:
        """The steps of thread ``i`` of vehicle ``a``, at an operation that
        touches only its own thread (they change vehicle ``a`` alone and depend
        on nothing else), as (label, the vehicle after) — with what
        :meth:`_invisible` would still have to ask of the rest of the state: a
        commitment that changes (are other commitments possible first?), a
        readiness for broadcasts that changes (may a broadcast come?).  None:
        no step, or a visible one.  Remembered per vehicle (by identity, the
        object kept in the entry), position and thread."""
        veh = state[a]
        ck = (id(veh), a, i)
        hit = self._local.get(ck)
        if hit is not None and hit[0] is veh:
            return hit[1]
        moves = [(lab, s2[a]) for lab, s2 in self.sem.thread_steps(state, a, i, t)]
        out: tuple[list[tuple[Label, Any]], bool, bool] | None = None
        if moves:
            check_commit = check_bcast = False
            visible = False
            f = self.facts(veh)
            for _, v2 in moves:
                if v2 is veh:
                    continue
                c2, b2 = self._counts(v2)
                if self.watch_commits:
                    c1 = f.committed
                    if c1 != c2:
                        if max(c1, c2) > 1:
                            visible = True
                            break
                        check_commit = True
                if self.broadcasts and f.bready != b2:
                    check_bcast = True
            out = None if visible else (moves, check_commit, check_bcast)
        if len(self._local) > self._LOCAL_MAX:
            self._local.clear()
        self._local[ck] = (veh, out)
        return out

    # a vehicle's own steps (automaton, signals, leader register, service
    # answers, synchronisations on its private names), taken alone when nothing
    # the vehicle may do before them depends on them (picc/verify/por.py)
    def vehicle_ample(self, state: GState, a: int, own_state: bool
                      ) -> list[tuple[Label, GState]] | None:
        """An invisible ample set of vehicle ``a``'s own steps, or None.  ``own_state``:
        steps that change modes or the leader register are allowed (the
        properties do not observe them)."""
        veh = state[a]
        sem = self.sem
        threads = veh[THREADS]
        steps = self._answer_ample(state, a)
        if steps:
            return steps

        vplan: _VehiclePlan | None
        if state is self._kstate:
            vv = self._vid_vplans
            vid = self._key[a]
            vplan = vv[vid] if vid < len(vv) else None
            if vplan is None:
                vplan = self._vplan(veh)            # (which may clear vv)
                while len(vv) <= vid:
                    vv.append(None)
                vv[vid] = vplan
        else:
            vplan = self._vplans.get(id(veh))
            if vplan is None or vplan.veh is not veh:
                vplan = self._vplan(veh)
        plan = vplan
        steps = self._private_sync_ample(state, a, plan.syncs)
        if steps or not own_state:
            return steps
        if plan.guards:
            emits, reads_ldr = plan.guard_emits, plan.guards_read_ldr
            eff, _ = self._may_now(state, a, (), True)
            if not any(e[0] in ("sigout", "role") or e[0] == "sigin" and e[1] in emits
                       or e[0] == "set_ldr" and reads_ldr for e in eff):
                steps = list(sem.guard_steps(state, a))
                if self._invisible(state, steps):
                    return steps
        for i, kind, name, emits, reads_ldr in plan.own:
            if kind == _SIGOUT:
                eff, _ = self._may_now(state, a, (i,), True)
                bad = any(e[0] in ("sigout", "role") or e[0] == "sigin" and e[1] in emits
                          or e[0] == "set_ldr" and reads_ldr for e in eff)
            elif kind == _SIGIN:
                eff, _ = self._may_now(state, a, (i,), True)
                bad = any(e[0] in ("sigout", "role") or e == ("sigin", name) for e in eff)
            elif kind == _GET_LDR:
                eff, _ = self._may_now(state, a, (i,), False)
                bad = ("set_ldr",) in eff
            else:
                eff, _ = self._may_now(state, a, (i,), False)
                bad = any(e[0] in ("sigout", "role", "get_ldr", "set_ldr") for e in eff)
            if not bad:
                steps = list(sem.thread_steps(state, a, i, threads[i]))
                if steps and self._invisible(state, steps, (a, i)):
                    return steps
        return None

    _VPLANS_MAX: Final = 1 << 17

    def _vplan(self, veh: Any) -> _VehiclePlan:
        """What :meth:`vehicle_ample` reads of the vehicle alone, remembered per
        vehicle object (kept in the entry)."""
        sem = self.sem
        plan = _VehiclePlan(veh)
        threads = veh[THREADS]
        # _private_sync_ample: per name, the threads at an operation on it,
        # when some but not all of them output
        by_chan: dict[Chan, list[int]] = {}
        for i, t in enumerate(threads):
            beh: str = t[0]
            st: int = t[1]
            op = sem.ops[beh][st]
            if isinstance(op, (_SendT, _RecvT)):
                c = t[2][op.chan] if op.chan < len(t[2]) else None
                if type(c) is _ChanT:
                    by_chan.setdefault(c, []).append(i)
        for c, idx in by_chan.items():
            senders = [i for i in idx if isinstance(sem.ops[threads[i][0]][threads[i][1]], Send)]
            if senders and len(senders) != len(idx):
                plan.syncs.append((c, idx, senders))
        auto, mode = veh[AUTO], veh[MODE]
        trs = (self.m.table.automata[auto].modes[mode].transitions
               if auto is not None and mode is not None and auto in self.m.table.automata else ())
        guards = [tr for tr in trs if tr.signal is None and sem.may_fire(tr)]
        plan.guards = bool(guards)
        if guards:
            plan.guard_emits = frozenset(e for tr in guards for e in tr.emits)
            plan.guards_read_ldr = any(_reads_ldr(tr) for tr in guards)
        for i, t in enumerate(threads):
            tb: str = t[0]
            ts: int = t[1]
            if sem.frozen_at[tb][ts]:
                continue
            op = sem.ops[tb][ts]
            if isinstance(op, _SigOutT):
                if guards:
                    continue          # the environment may move the automaton first
                fired = [tr for tr in trs if tr.signal == op.name]
                plan.own.append((i, _SIGOUT, op.name, frozenset(e for tr in fired for e in tr.emits),
                                 any(_reads_ldr(tr) for tr in fired)))
            elif isinstance(op, _SigInT):
                if guards or op.name not in veh[LATCH]:
                    continue
                plan.own.append((i, _SIGIN, op.name, frozenset(), False))
            elif isinstance(op, _QueryT) and op.name == "get_ldr":
                plan.own.append((i, _GET_LDR, op.name, frozenset(), False))
            elif isinstance(op, _CommandT) and op.name in _STATEFUL:
                # signals the threads send are in `bad`; the environment's moves
                # (guards) must not read the register
                if guards and auto is not None and self._auto_reads_ldr(auto):
                    continue
                plan.own.append((i, _COMMAND, op.name, frozenset(), False))
        if len(self._vplans) > self._VPLANS_MAX:
            self._vplans.clear()
            self._vid_vplans.clear()
        self._vplans[id(veh)] = plan
        return plan

    def _auto_reads_ldr(self, auto: str) -> bool:
        hit = self._reads_ldr.get(auto)
        if hit is None:
            at = self.m.table.automata.get(auto)
            hit = at is not None and any(_reads_ldr(tr) for md in at.modes.values()
                                         for tr in md.transitions)
            self._reads_ldr[auto] = hit
        return hit

    def _answer_ample(self, state: GState, a: int) -> list[tuple[Label, GState]] | None:
        """The answers to one service request whose reply name only the waiting
        thread holds, and whose answers read nothing that may change (a join
        rule that has picked already, or every answer): they commute with
        every other step."""
        veh = state[a]
        for k, (name, reply, args) in enumerate(veh[SERV]):
            if name in _JOIN_SERVICES and self.opts.services == "rule" and veh[JOIN] is None:
                continue
            if type(reply) is not _ChanT or any(sv[1] == reply or reply in sv[2]
                                              for j, sv in enumerate(veh[SERV]) if j != k):
                continue
            if self.holders(state, reply) != 1 or reply not in self.facts(veh).holds:
                continue
            u = next(u for u in veh[THREADS] if reply in u[2])
            op = self.m.behaviors[u[0]].states[u[1]].op
            if not isinstance(op, _RecvT) or u[2][op.chan] != reply:
                continue
            steps = [st for st in self.sem.env_steps(state, a)
                     if st[0][0] == "answer" and st[0][2] == name and st[0][3] == args
                     and st[1][a][SERV] == veh[SERV][:k] + veh[SERV][k + 1:]]
            if steps and self._invisible(state, steps, (a, veh[THREADS].index(u))):
                return steps
        return None

    def _private_sync_ample(self, state: GState, a: int,
                            syncs: list[tuple[Chan, list[int], list[int]]]
                            ) -> list[tuple[Label, GState]] | None:
        """Every synchronisation on one name only vehicle ``a`` holds, when no
        thread of the vehicle may come to compete for it first (the order in
        which a lock serves its waiters is then settled here alone).
        ``syncs``: per name, the threads at an operation on it and those of
        them that output (:meth:`_vplan`)."""
        if not syncs:
            return None
        threads = state[a][THREADS]
        private = None
        for c, idx, senders in syncs:
            if private is None:
                private = self.private_names(state, a)
            if c not in private:
                continue
            # every thread at an operation on c takes part; none may be at a
            # choice or a replicated input on c
            if any(c in u[2] and i not in idx and any(
                    inp[0] == "recv" and inp[1] == c for inp in self.sem.inputs(u))
                   for i, u in enumerate(threads)):
                continue
            _, names = self._may_now(state, a, tuple(idx), False)
            if c in names:
                continue
            steps: list[tuple[Label, GState]] = []
            for i in senders:
                steps.extend(self.sem.thread_steps(state, a, i, threads[i]))
            who = (a, senders[0]) if len(senders) == 1 else None
            if steps and self._invisible(state, steps, who):
                return steps
        return None

    def _invisible(self, state: GState, steps: list[tuple[Label, GState]],
                   who: tuple[int, int] | None = None) -> bool:
        """No step of the set changes what a property or a broadcast observes,
        here or after anything that may happen before it.

        A thread entering (or leaving) a committed state is invisible to
        exclusive_cooperation when the vehicle has no (other) committed thread
        and none of its other threads may come to one first (``who``: the
        thread, vehicle and index, whose steps these are)."""
        bcast = None
        for _, s2 in steps:
            for d, (v1, v2) in enumerate(zip(state, s2)):
                if v1 is v2:
                    continue
                c2, b2 = self._counts(v2)
                if self.watch_commits:
                    c1 = self.facts(v1).committed
                    if c1 != c2:
                        if who is None or who[0] != d or max(c1, c2) > 1:
                            return False
                        if not self._no_other_commit(state, d, who[1]):
                            return False
                if self.broadcasts and self.facts(v1).bready != b2:
                    # readiness for r(...) decides what a broadcast reaches
                    if bcast is None:
                        bcast = self._bcast_possible(state)
                    if bcast:
                        return False
        return True

    def _holds(self, p: Property, s: GState, key: tuple[int, ...]) -> bool:
        """An invariant in a state; one that is a test of each vehicle is
        asked once per interned vehicle: vehicles are numbered as they are
        interned, every number below ``checked`` has been tested (all the
        vehicles interned so far, those of this state among them: a pure
        test, asked of each once), and the state holds unless one of its
        vehicles is among those that failed."""
        if p.vpred is None:
            assert p.pred is not None
            return p.pred(s)
        memo = self._vholds.get(p.name)
        if memo is None:
            memo = self._vholds[p.name] = [0, set()]
        vehicles = self._canon_memo.vehicles
        top = len(vehicles)
        if top > memo[0]:
            vpred = p.vpred
            for vid in range(memo[0], top):
                if not vpred(vehicles[vid]):
                    memo[1].add(vid)
            memo[0] = top
        bad = memo[1]
        return not bad or bad.isdisjoint(key)

    def _bcast_possible(self, state: GState) -> bool:
        """Some thread may yet broadcast (remembered for the last state asked about)."""
        last = self._bcast_last
        if last[0] is state:
            return last[1]
        hit = any(f.may_bcast for f in self.state_facts(state))
        self._bcast_last = (state, hit)
        return hit

    def _may_now(self, state: GState, a: int, excluded: tuple[int, ...], auto_frozen: bool
                 ) -> tuple[frozenset[Any], frozenset[Chan]]:
        """:meth:`may_do` of vehicle ``a`` (whether a broadcast may come asked
        only then)."""
        return self.may_do(state, a, excluded, auto_frozen, self._bcast_possible(state))

    def _no_other_commit(self, state: GState, a: int, i: int) -> bool:
        eff, _ = self.may_do(state, a, (i,), False, self._bcast_possible(state))
        return ("commit",) not in eff

    _MAY_MAX: Final = 1 << 17

    def may_do(self, state: GState, a: int, excluded: tuple[int, ...], auto_frozen: bool,
               bcast_possible: bool) -> tuple[frozenset[Any], frozenset[Chan]]:
        """:meth:`FutureAnalysis.may_do` for vehicle ``a``: a function of the
        vehicle, its private names and the arguments, remembered per vehicle
        object (kept in the entry)."""
        veh = state[a]
        private = self.private_names(state, a)
        mk = (id(veh), excluded, auto_frozen, bcast_possible, private)
        hit = self._may.get(mk)
        if hit is not None and hit[0] is veh:
            return hit[1]
        # (the frozen table, not the method: no call per thread)
        out = self.future.may_do(state, a, frozenset(excluded), auto_frozen, bcast_possible,
                                 self.sem.frozen_at, private)
        if len(self._may) > self._MAY_MAX:
            self._may.clear()
        self._may[mk] = (veh, out)
        return out

    def sync_candidate(self, state: GState, a: int, i: int, t: Any) -> bool:
        """An output on a channel that only it and one plain input hold, or to a
        replicated input (copies commute): that synchronisation is independent."""
        beh: str = t[0]
        st: int = t[1]
        frame: tuple[Any, ...] = t[2]
        op = self.sem.ops[beh][st]
        if not isinstance(op, _SendT):
            return False
        chan = frame[op.chan] if op.chan < len(frame) else None
        if type(chan) is not _ChanT:
            # no step at all (the output is stuck): as good as no candidate
            return False
        return not any(chan in f.blocked for f in self.state_facts(state))

    def holders(self, state: GState, chan: Any) -> int:
        """How many threads hold ``chan``."""
        return sum([f.holds.get(chan, 0) for f in self.state_facts(state)])

    def _holders(self, state: GState, t: Any) -> int:
        """How many threads hold the channel thread ``t`` outputs on."""
        beh: str = t[0]
        st: int = t[1]
        frame: tuple[Any, ...] = t[2]
        op = self.sem.ops[beh][st]
        return self.holders(state, frame[op.chan])

    # ------------------------------------------------------------ search
    # the collector's first threshold while the search runs: a state's
    # successors allocate thousands of short-lived tuples, almost none of them
    # in a cycle, and the default (700) collects the youngest generation
    # several times per state for nothing
    GC_THRESHOLD: Final = 100_000

    def run(self) -> Result:
        thresholds = gc.get_threshold()
        gc.set_threshold(max(thresholds[0], self.GC_THRESHOLD), *thresholds[1:])
        try:
            return self._run()
        finally:
            gc.unfreeze()              # (frozen while it ran: see below)
            gc.set_threshold(*thresholds)

    def _run(self) -> Result:
        t0 = time.perf_counter()
        res = Result()
        sem = self.sem
        invariants = [p for p in self.props if p.kind in ("invariant", "stuck")]
        eventuallies = [p for p in self.props if p.kind == "eventually"]
        want = {p.kind for p in self.props}
        need_graph = bool(eventuallies)
        for p in self.props:
            res.verdicts[p.name] = None
        found: dict[str, Violation] = {}

        init_ctx: Context | None
        if self._canon is self._canon_memo:
            init_key, init, init_ctx = self._canon_memo.with_context(sem.initial())
        else:
            init_key, init = self._canon(sem.initial())
            init_ctx = None
        table = StateTable(len(init_key), self._canon_memo.vehicles)   # state key -> index
        table.add(init_key)
        store = StateStore(self._canon_memo.vehicles, table)
        parents = array("i", [-1])
        on_stack = bytearray(1)
        transitions = 0
        max_states = self.opts.max_states

        first = array("I", [0])           # per state: the vehicle to try first (POR)
        # (bound once: a method looked up by name per state costs more than the call)
        push_parent: Callable[[int], None] = parents.append
        push_on_stack: Callable[[int], None] = on_stack.append
        push_first: Callable[[int], None] = first.append
        max_mb = self.opts.max_memory_mb or default_memory_mb()
        progress = self.opts.progress
        next_check = self.opts.check_every
        last_report = t0
        # per eventually property: whether it holds in each state, by index
        # (then whether a state where it holds is reachable: Reach)
        goods = [(p.pred, bytearray()) for p in eventuallies if p.pred is not None]
        reach = Reach([g for _, g in goods])
        reach.discover(0)
        # without partial-order reduction inert threads step: their steps are
        # stuttering, as for the reduced search (which freezes them)
        marked = None if sem.freeze_inert else sem.successors_marked

        def expand(k: int, sk: tuple[int, ...], s: GState, ctx: Context | None
                   ) -> tuple[list[Succ], int]:
            """The successors of state ``k``, and the index of the first one
            if the cycle proviso looked it up (-2 if not): nothing is added to
            the table before the search comes to it, so it need not look
            again."""
            nonlocal transitions
            j0 = -2
            for p in invariants:
                if p.name not in found and p.pred is not None and not self._holds(p, s, sk):
                    found[p.name] = Violation(p, k)
            for pred, good in goods:
                good.append(1 if pred(s) else 0)
            self._kstate, self._key = s, sk
            steps = self.ample(s, first[k]) if self.opts.por else None
            cs: list[Succ] = []
            # (a method called on self: a direct call in the compiled code)
            if steps is not None:
                cs = [self._successor(lab, s2, s, sk, ctx) for lab, s2 in steps]
                for q, c in enumerate(cs):  # cycle proviso: never close a cycle with an ample set
                    j = table.find(c[1])
                    if q == 0:
                        j0 = j
                    if j >= 0 and on_stack[j]:
                        steps = None
                        j0 = -2
                        break
            stutter: list[int] | None = None
            if steps is None:
                if marked is None:
                    cs = [self._successor(lab, s2, s, sk, ctx) for lab, s2 in sem.successors(s)]
                else:
                    cs, stutter = [], []
                    for lab, s2, mark in marked(s):
                        cs.append(self._successor(lab, s2, s, sk, ctx))
                        stutter.append(mark)
            transitions += len(cs)
            if "orphan" in want and "no_orphan_message" not in found:
                for lab, _, _, _, _ in cs:
                    dropped = sem.dropped_signal(lab)
                    if dropped is not None:
                        found["no_orphan_message"] = Violation(
                            self._prop("no_orphan_message"), k, lab,
                            f"signal `{dropped}` sent to the automaton in a mode with no "
                            "transition for it: it is dropped")
                        break
            # without the reduction, inert threads' steps are stuttering; a
            # self-loop is no way on unless it did work in place (a period)
            if stutter is None:
                end = all(c[1] == sk or c[0][0] == "crash" for c in cs)
            else:
                end = all(x == STUTTER or c[0][0] == "crash" or (c[1] == sk and x != IN_PLACE)
                          for c, x in zip(cs, stutter))
            if end:  # a crash: no way on
                self._terminal(k, s, found)
            return cs, j0

        dropped0 = sem.startup_dropped() if "orphan" in want else None
        if dropped0 is not None:     # in a first period (the periodic schedule's start-up)
            found["no_orphan_message"] = Violation(
                self._prop("no_orphan_message"), 0, None,
                f"signal `{dropped0}` sent to the automaton in a mode with no transition "
                "for it (in the vehicle's first period): it is dropped")
        cs0, j0 = expand(0, init_key, init, init_ctx)
        # (state, its successors, the next one's position, the first one's
        # index if known: see expand)
        stack: list[tuple[int, list[Succ], int, int]] = [(0, cs0, 0, j0)]
        on_stack[0] = 1
        safety = [p.name for p in self.props if p.kind != "eventually"]
        stop_early = not eventuallies and bool(safety)
        nfound = -1                       # len(found) when last looked at
        while stack:
            if stop_early and len(found) != nfound:
                nfound = len(found)
                if all(n in found for n in safety):
                    res.complete = False      # every property already has its counterexample
                    res.stopped = True
                    break
            k, cs, pos, j0 = stack[-1]
            if pos >= len(cs):
                stack.pop()
                on_stack[k] = 0
                if need_graph:
                    reach.finish(k, stack[-1][0] if stack else -1)
                continue
            stack[-1] = (k, cs, pos + 1, -2)
            _, ck, cstate, moved, cctx = cs[pos]
            j = j0 if pos == 0 and j0 != -2 else table.find(ck)
            if j < 0:
                if len(table) >= max_states:
                    res.complete = False
                    res.limit = "states"
                    continue
                if len(table) >= next_check:
                    next_check += self.opts.check_every
                    # what is stored stays: the collector need not scan it again
                    gc.freeze()
                    mb = rss_mb()
                    if mb > max_mb:
                        res.complete = False
                        res.limit = "memory"
                        break
                    now = time.perf_counter()
                    if progress is not None and now - last_report >= self.opts.progress_every_s:
                        last_report = now
                        progress(Progress(len(store), len(store) / max(now - t0, 1e-9),
                                          len(stack), mb))
                j = table.add(ck)
                push_parent(k)
                push_on_stack(1)
                push_first(moved)
                if need_graph:
                    reach.discover(j)
                cs, j0 = expand(j, ck, cstate, cctx)
                stack.append((j, cs, 0, j0))
                continue
            if need_graph and j != k:
                reach.edge(k, j)
        if need_graph:
            for p, (_, good) in zip(eventuallies, goods):
                if not res.complete:
                    res.unknown.add(p.name)
                    continue
                # the first state (in the search's order) from which no state
                # where it holds is reachable
                bad = good.find(0)
                if bad >= 0:
                    found[p.name] = Violation(p, bad, None,
                                              "from this state no state where it holds is reachable")
        if not res.complete:
            for p in self.props:
                if p.name not in found:
                    res.unknown.add(p.name)
        budget = 2 * len(store) + 1000
        for name, v in found.items():
            if v.prop.kind != "eventually":
                self._shortest(v, budget)
            res.verdicts[name] = v
        res.states = len(store)
        res.transitions = transitions
        res.parents = parents
        res.store = store
        res.seconds = time.perf_counter() - t0
        res.max_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        return res

    def _shortest(self, v: Violation, budget: int) -> None:
        """Search breadth-first (same reductions) for a shortest path to a state
        violating ``v``'s property, so that the counterexample shows only what
        the violation needs; keeps the depth-first one if none is found within
        ``budget`` states."""
        sem = self.sem
        init = self.canon(sem.initial())
        parent: dict[GState, GState | None] = {init: None}
        queue: deque[GState] = deque([init])
        kind = v.prop.kind
        while queue and len(parent) < budget:
            s = queue.popleft()
            if kind in ("invariant", "stuck") and v.prop.pred is not None and not v.prop.pred(s):
                hit: Label | None = None
            else:
                steps = self.ample(s) if self.opts.por else None
                if steps is None:
                    steps = list(sem.successors(s))
                cs = [(lab, self.canon(s2)) for lab, s2 in steps]
                hit = None
                found = False
                if kind == "orphan" and v.step is not None:
                    hit = next((lab for lab, _ in cs if sem.dropped_signal(lab) is not None), None)
                    found = hit is not None
                elif kind in ("deadlock", "orphan", "stuck") and all(
                        c == s or lab[0] == "crash" for lab, c in cs):
                    found = bool(blocked_threads(self.m, s) if kind != "orphan"
                                 else orphans_in(self.m, s))
                if not found:
                    for _, c in cs:
                        if c not in parent:
                            parent[c] = s
                            queue.append(c)
                    continue
            path: list[GState] = []
            cur: GState | None = s
            while cur is not None:
                path.append(cur)
                cur = parent[cur]
            v.path = path[::-1]
            if hit is not None:
                v.step = hit
            return

    def _prop(self, name: str) -> Property:
        return next(p for p in self.props if p.name == name)

    def _terminal(self, k: int, s: GState, found: dict[str, Violation]) -> None:
        kinds = {p.kind: p for p in self.props}
        blocked = blocked_threads(self.m, s)
        names = ", ".join(f"vehicle {a} at {self.m.behaviors[t[0]].states[t[1]].name}"
                          for a, t in blocked)
        for kind, text in (("deadlock", "no step is possible; blocked"),
                           ("stuck", "nothing can move; waiting for ever")):
            if blocked and kind in kinds and kinds[kind].name not in found:
                found[kinds[kind].name] = Violation(kinds[kind], k, None, f"{text}: {names}")
        if "orphan" in kinds and kinds["orphan"].name not in found:
            orphans = orphans_in(self.m, s)
            if orphans:
                found[kinds["orphan"].name] = Violation(
                    kinds["orphan"], k, None, "never received: " + "; ".join(orphans))


# Reach: the low number of a state whose component is complete
_DONE: Final = 0xFFFFFFFF


class Reach:
    """Which states reach one where an eventually property holds (AG EF p),
    found during the depth-first search itself (Tarjan's strongly connected
    components): per state its discovery index (its index in the store) and
    the lowest index it reaches among the states whose component is not
    complete yet (``_DONE`` once it is), and, in each property's flags (set
    where p holds as states are expanded), whether a p-state is reachable.
    A state's flag takes those of its successors in completed components
    (final) and of its children; a component's members, once it is complete,
    all take the flag if any has it.  When the search is done, a flag is 0
    exactly where no p-state is reachable; nothing of the graph's edges is
    kept."""

    def __init__(self, goods: list[bytearray]) -> None:
        self.goods = goods
        self.low = array("I")        # per state: see above
        # the states whose component is not complete (a list: short, and
        # read and popped by the compiled code without a call)
        self.stack: list[int] = []
        self._push_low: Callable[[int], None] = self.low.append

    def discover(self, j: int) -> None:
        """State ``j`` (the next index) is stored."""
        self._push_low(j)
        self.stack.append(j)

    def edge(self, k: int, j: int) -> None:
        """An edge from ``k`` (being expanded) to ``j``, discovered before."""
        low = self.low
        if low[j] != _DONE and j < low[k]:
            low[k] = j
        for g in self.goods:
            if g[j] and not g[k]:
                g[k] = 1

    def finish(self, k: int, parent: int) -> None:
        """Every successor of ``k`` has been looked at; ``parent``: the state
        whose successor it was (-1 for the first)."""
        low = self.low
        lk = low[k]
        if lk == k:                      # the root of a component: it is complete
            stack = self.stack
            top = len(stack) - 1
            if stack[top] == k:          # (mostly) a component of one state
                stack.pop()
                low[k] = _DONE
            else:
                start = top
                while stack[start] != k:
                    start -= 1
                for g in self.goods:
                    hit = False
                    for q in range(start, top + 1):
                        if g[stack[q]]:
                            hit = True
                            break
                    if hit:
                        for q in range(start, top + 1):
                            g[stack[q]] = 1
                for q in range(start, top + 1):
                    low[stack[q]] = _DONE
                del stack[start:]
        elif lk < low[parent]:           # (a state that is no root has a parent)
            low[parent] = lk
        if parent >= 0:
            for g in self.goods:
                if g[k] and not g[parent]:
                    g[parent] = 1


class StateTable:
    """The visited set, compact: per state its key (the ids of its interned
    vehicles, ``width`` of them) packed into one array of 16-bit numbers
    (32-bit once an id needs it), the low 32 bits of the key's hash, and an
    open-addressing table of state indices (linear probing, at most half
    full).  About ``2 * width + 12`` bytes per state, against some 250 for a
    dictionary from key tuples to indices (the tuple, its entry, the index
    as an int object)."""

    def __init__(self, width: int, vehicles: list[Any], start: int = 1 << 15) -> None:
        """``start``: the first number of slots, a power of two (the default,
        128 KB, needs no growing, that is rehashing every state, below 16,384
        states)."""
        self.width = width
        self.vehicles = vehicles                 # id -> interned vehicle (ids are below its length)
        self.ids = array("H")                    # keys, ``width`` numbers per state
        self.wide = False                        # ids are 32-bit numbers
        # a key's numbers as the bytes of ``ids`` (one call, not one per number)
        self._pack = struct.Struct(f"={width}H").pack
        self._put: Callable[[bytes], None] = self.ids.frombytes
        self.hashes = array("I")                 # per state: its key's hash, low 32 bits
        self._put_hash: Callable[[int], None] = self.hashes.append
        # a state's index + 1, or 0 (unsigned: an array of them sets an item
        # without parsing arguments)
        self.slots = array("I", bytes(4 * start))
        self.mask = start - 1
        self.count = 0
        # the key :meth:`find` looked up last and its hash (the search adds
        # the key it did not find: its hash is not computed again)
        self._last_key: tuple[int, ...] = ()
        self._last_hash = 0

    def __len__(self) -> int:
        return self.count

    def find(self, key: tuple[int, ...]) -> int:
        """The index of the state with this key, or -1."""
        h = hash(key) & 0xFFFFFFFF
        self._last_key = key
        self._last_hash = h
        slots, hashes, ids, w, mask = self.slots, self.hashes, self.ids, self.width, self.mask
        pos = h & mask
        while True:
            j = slots[pos] - 1
            if j < 0:
                return -1
            if hashes[j] == h:
                base = j * w
                t = 0
                while t < w and ids[base + t] == key[t]:
                    t += 1
                if t == w:
                    return j
            pos = (pos + 1) & mask

    def add(self, key: tuple[int, ...]) -> int:
        """Store a key not stored yet; its index."""
        if len(key) != self.width:
            raise ValueError(f"a key of {len(key)} vehicles in a table of {self.width}")
        if not self.wide and len(self.vehicles) > 0x10000:
            self.ids = array("I", self.ids)
            self._pack = struct.Struct(f"={self.width}I").pack
            self._put = self.ids.frombytes
            self.wide = True
        j = self.count
        h = self._last_hash if key is self._last_key else hash(key) & 0xFFFFFFFF
        self._put(self._pack(*key))
        self._put_hash(h)
        self.count = j + 1
        if 2 * self.count > self.mask + 1:
            self._grow()
        else:
            self._place(j, h)
        return j

    def _place(self, j: int, h: int) -> None:
        slots, mask = self.slots, self.mask
        pos = h & mask
        while slots[pos]:
            pos = (pos + 1) & mask
        slots[pos] = j + 1

    def _grow(self) -> None:
        size = 2 * (self.mask + 1)
        self.slots = array("I", bytes(4 * size))
        self.mask = size - 1
        slots, mask = self.slots, self.mask
        for j, h in enumerate(self.hashes):
            pos = h & mask
            while slots[pos]:
                pos = (pos + 1) & mask
            slots[pos] = j + 1

    def key(self, i: int) -> tuple[int, ...]:
        w = self.width
        return tuple(self.ids[i * w:(i + 1) * w])

    def nbytes(self) -> int:
        """The bytes its arrays take."""
        return sum(a.buffer_info()[1] * a.itemsize for a in (self.ids, self.hashes, self.slots))


class StateStore(Sequence[GState]):
    """The explored states by index, kept as their keys (:class:`StateTable`);
    a state is put together again when asked for."""

    def __init__(self, vehicles: list[Any], table: StateTable) -> None:
        self._vehicles = vehicles
        self.table = table

    def __len__(self) -> int:
        return len(self.table)

    def key(self, i: int) -> tuple[int, ...]:
        return self.table.key(i)

    def __getitem__(self, i: Any) -> Any:
        vs = self._vehicles
        if isinstance(i, slice):
            return [tuple([vs[x] for x in self.table.key(k)])
                    for k in range(*i.indices(len(self.table)))]
        if i < 0:
            i += len(self.table)
        if not 0 <= i < len(self.table):
            raise IndexError(i)
        return tuple([vs[x] for x in self.table.key(i)])

    def __iter__(self) -> Iterator[GState]:
        vs = self._vehicles
        for k in range(len(self.table)):
            yield tuple([vs[x] for x in self.table.key(k)])


def _reads_ldr(tr: Any) -> bool:
    """An automaton transition reads the leader register (a reset from ``ldr``,
    or a new automaton whose start does)."""
    return bool(tr.become) or any(src == "ldr" for _, src in tr.resets)


def verify(model: Model, sem: Semantics, props: list[Property], opts: Options) -> tuple[Result, Explorer]:
    ex = Explorer(model, sem, props, opts)
    return ex.run(), ex


__all__ = ["Any", "Explorer", "Options", "Result", "StateTable", "Violation", "verify"]
