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
  commute with every other step and no property observes them; and where one
  thread can make a step that touches only itself (``tau``, ``new``, ``||``,
  match, a call within the behavior, ``get_id``, a stateless command, a
  service request), or a synchronisation on a channel only the two partners
  hold (or into a replicated input, whose copies commute), and that changes
  no property's view, that step alone is the ample set (C0–C2), unless one of its successors is on the depth-first stack, in which case
  the state is expanded fully (the cycle proviso C3);
* a vehicle's own steps — its automaton's guarded transitions, a thread's
  signal to or from the automaton, ``get_ldr``/``set_ldr`` — are taken alone
  when every other thread of that vehicle is *dormant*: its future (copies it
  may spawn included) never touches the vehicle's shared state, or it waits
  on a channel nobody else holds (names spread only from holders, so it never
  moves), or it is a broadcast listener and no thread can broadcast any more.
  Used with the built-in properties only (they do not observe modes).
"""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field
from typing import Any

from picc.runtime.ir import (
    Bcast,
    BRecv,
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
from picc.verify.model import STATEFUL_COMMANDS, Model
from picc.verify.properties import (
    Property,
    blocked_threads,
    committed_count,
    orphans_in,
)
from picc.verify.state import SERV, THREADS, GState, canonical
from picc.verify.step import Label, Semantics


@dataclass
class Options:
    symmetry: bool = True
    por: bool = True
    max_states: int = 2_000_000
    services: str = "rule"


@dataclass
class Violation:
    prop: Property
    state: int                         # index of the (canonical) state
    step: Label | None = None          # the offending last step, when it is one
    reason: str = ""


@dataclass
class Result:
    states: int = 0
    transitions: int = 0
    seconds: float = 0.0
    max_rss_mb: float = 0.0
    complete: bool = True
    stopped: bool = False              # stopped once every property had a counterexample
    verdicts: dict[str, Violation | None] = field(default_factory=dict)
    unknown: set[str] = field(default_factory=set)
    parents: list[int] = field(default_factory=list)
    store: list[GState] = field(default_factory=list)
    violations_extra: dict[str, Violation] = field(default_factory=dict)

    def path(self, index: int) -> list[int]:
        out = []
        while index >= 0:
            out.append(index)
            index = self.parents[index]
        return out[::-1]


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
        # the vehicle-level reduction assumes properties blind to modes and registers
        self.vehicle_por = all(p.kind != "invariant" or p.name == "exclusive_cooperation"
                               for p in props) and all(
            p.kind != "eventually" or p.name == "joiners_become_followers" for p in props)
        self.broadcasts = any(isinstance(st.op, Bcast) for bt in model.behaviors.values()
                              for st in bt.states)

    def _b_ready(self, veh: Any) -> int:
        return sum(1 for t in veh[THREADS] for inp in self.sem.inputs(t) if inp[0] == "brecv")

    def canon(self, s: GState) -> GState:
        return canonical(s, self.classes)

    # ------------------------------------------------------------ POR
    def ample(self, state: GState) -> list[tuple[Label, GState]] | None:
        """A set of steps of one thread (or one private synchronisation) that is
        independent of every other step and invisible, or None."""
        sem = self.sem
        for a, veh in enumerate(state):
            for i, t in enumerate(veh[THREADS]):
                if sem.frozen(t):
                    continue
                if sem.local_only(state, a, i):
                    steps = list(sem.thread_steps(state, a, i, t))
                elif self.sync_candidate(state, a, i, t):
                    steps = list(sem.thread_steps(state, a, i, t))
                    if len(steps) != 1:
                        continue
                    lab = steps[0][0]
                    if (self._holders(state, t) > 2 and not isinstance(
                            self.m.behaviors[lab[7]].states[lab[8]].op, Replicate)):
                        continue
                    # names it hands over must be its own: the peer tables it
                    # rewrites for them are read by no other thread's output
                    if any(sum(1 for w in state for u in w[THREADS] if c in u[2]) > 1
                           for c in lab[6] if type(c) is Chan):
                        continue
                else:
                    continue
                if not steps or not self._invisible(state, steps):
                    continue
                return steps
        if self.vehicle_por:
            for a in range(len(state)):
                vsteps = self.vehicle_ample(state, a)
                if vsteps and self._invisible(state, vsteps):
                    return vsteps
        return None

    # a vehicle's own steps (automaton, signals, leader register), taken alone
    # when no other thread of the vehicle can ever interfere with them
    def _dormant(self, state: GState, a: int, j: int, bcast_possible: bool) -> bool:
        """Thread ``j`` of vehicle ``a`` will never touch the vehicle's shared state
        before one of the candidate steps does."""
        u = state[a][THREADS][j]
        beh, st, frame = u
        info = self.m.info[beh]
        if self.sem.frozen(u) or not self.m.touches[beh][st]:
            return True
        op = self.m.behaviors[beh].states[st].op
        if isinstance(op, Replicate):
            gbeh = op.target[0] if op.target is not None else beh
            gop = self.m.behaviors[gbeh].states[op.guard].op
            if isinstance(gop, BRecv):
                return not bcast_possible
            if isinstance(gop, Recv):
                if op.target is None:
                    chan = frame[gop.chan]
                else:
                    arg = op.args[gop.chan] if gop.chan < len(op.args) else None
                    chan = frame[arg] if isinstance(arg, int) and arg < len(frame) else None
                return self._private(state, chan, u)
            return False
        if isinstance(op, Recv):
            return self._private(state, frame[op.chan], u)
        del info
        return False

    def _private(self, state: GState, chan: Any, owner: Any) -> bool:
        """Nobody but ``owner`` holds ``chan``: an input on it never completes."""
        if type(chan) is not Chan:
            return True
        for veh in state:
            for sv in veh[SERV]:
                if sv[1] == chan or chan in sv[2]:
                    return False
            for u in veh[THREADS]:
                if u is not owner and chan in u[2]:
                    return False
        return True

    def vehicle_ample(self, state: GState, a: int) -> list[tuple[Label, GState]] | None:
        veh = state[a]
        sem = self.sem
        threads = veh[THREADS]
        guards = list(sem.guard_steps(state, a))
        bcast_possible = any(self.m.bcasts[u[0]][u[1]] and not sem.frozen(u)
                             for w in state for u in w[THREADS])
        if guards:
            if all(self._dormant(state, a, j, bcast_possible) for j in range(len(threads))):
                return guards
            return None
        for i, t in enumerate(threads):
            op = self.m.behaviors[t[0]].states[t[1]].op
            internal = (isinstance(op, (SigIn, SigOut))
                        or isinstance(op, Query) and op.name == "get_ldr"
                        or isinstance(op, Command) and op.name in STATEFUL_COMMANDS)
            if not internal or sem.frozen(t):
                continue
            if not all(j == i or self._dormant(state, a, j, bcast_possible)
                       for j in range(len(threads))):
                return None
            steps = list(sem.thread_steps(state, a, i, t))
            return steps or None
        return None

    def _invisible(self, state: GState, steps: list[tuple[Label, GState]]) -> bool:
        for _, s2 in steps:
            for d, (v1, v2) in enumerate(zip(state, s2)):
                if v1 is v2:
                    continue
                if committed_count(self.m, v1) != committed_count(self.m, v2):
                    return False
                if self.broadcasts and self._b_ready(v1) != self._b_ready(v2):
                    return False      # readiness for r(...) decides what a broadcast reaches
        return True

    def sync_candidate(self, state: GState, a: int, i: int, t: Any) -> bool:
        """An output on a channel that only it and one plain input hold, or to a
        replicated input (copies commute): that synchronisation is independent."""
        beh, st, frame = t
        op = self.m.behaviors[beh].states[st].op
        if not isinstance(op, Send):
            return False
        chan = frame[op.chan] if op.chan < len(frame) else None
        for veh in state:
            for u in veh[THREADS]:
                if chan in u[2] and isinstance(self.m.behaviors[u[0]].states[u[1]].op, Select):
                    return False
            for sv in veh[SERV]:
                if sv[1] == chan or chan in sv[2]:
                    return False
        return True

    def _holders(self, state: GState, t: Any) -> int:
        """How many threads hold the channel thread ``t`` outputs on."""
        beh, st, frame = t
        op = self.m.behaviors[beh].states[st].op
        chan = frame[op.chan]
        return sum(1 for veh in state for u in veh[THREADS] if chan in u[2])

    # ------------------------------------------------------------ search
    def run(self) -> Result:
        t0 = time.perf_counter()
        res = Result()
        sem = self.sem
        invariants = [p for p in self.props if p.kind == "invariant"]
        eventuallies = [p for p in self.props if p.kind == "eventually"]
        want = {p.kind for p in self.props}
        need_graph = bool(eventuallies)
        for p in self.props:
            res.verdicts[p.name] = None
        found: dict[str, Violation] = {}

        init = self.canon(sem.initial())
        index: dict[GState, int] = {init: 0}
        store = [init]
        parents = [-1]
        succ: list[list[int]] = [[]] if need_graph else []
        on_stack = bytearray(1)
        transitions = 0
        max_states = self.opts.max_states

        def expand(k: int) -> list[tuple[Label, GState]]:
            nonlocal transitions
            s = store[k]
            for p in invariants:
                if p.name not in found and p.pred is not None and not p.pred(s):
                    found[p.name] = Violation(p, k)
            steps = self.ample(s) if self.opts.por else None
            cs: list[tuple[Label, GState]] = []
            if steps is not None:
                cs = [(lab, self.canon(s2)) for lab, s2 in steps]
                for _, c in cs:       # cycle proviso: never close a cycle with an ample set
                    j = index.get(c)
                    if j is not None and on_stack[j]:
                        steps = None
                        break
            if steps is None:
                cs = [(lab, self.canon(s2)) for lab, s2 in sem.successors(s)]
            transitions += len(cs)
            if "orphan" in want and "no_orphan_message" not in found:
                for lab, _ in cs:
                    if lab[0] == "sigout" and lab[5] is None:
                        found["no_orphan_message"] = Violation(
                            self._prop("no_orphan_message"), k, lab,
                            f"signal `{lab[4]}` sent to the automaton in a mode with no "
                            "transition for it: it is dropped")
                        break
            if all(c == s for _, c in cs):
                self._terminal(k, s, found)
            return cs

        stack: list[tuple[int, list[tuple[Label, GState]], int]] = [(0, expand(0), 0)]
        on_stack[0] = 1
        safety = [p.name for p in self.props if p.kind != "eventually"]
        while stack:
            if not eventuallies and safety and all(n in found for n in safety):
                res.complete = False      # every property already has its counterexample
                res.stopped = True
                break
            k, cs, pos = stack[-1]
            if pos >= len(cs):
                stack.pop()
                on_stack[k] = 0
                continue
            stack[-1] = (k, cs, pos + 1)
            c = cs[pos][1]
            j = index.get(c)
            if j is None:
                if len(store) >= max_states:
                    res.complete = False
                    continue
                j = len(store)
                index[c] = j
                store.append(c)
                parents.append(k)
                on_stack.append(1)
                if need_graph:
                    succ.append([])
                    succ[k].append(j)
                stack.append((j, expand(j), 0))
                continue
            if need_graph and j != k:
                succ[k].append(j)
        if need_graph:
            for p in eventuallies:
                if not res.complete:
                    res.unknown.add(p.name)
                    continue
                bad = self._ag_ef(store, succ, p)
                if bad is not None:
                    found[p.name] = Violation(p, bad, None,
                                              "from this state no state where it holds is reachable")
        if not res.complete:
            for p in self.props:
                if p.name not in found:
                    res.unknown.add(p.name)
        for name, v in found.items():
            res.verdicts[name] = v
        res.states = len(store)
        res.transitions = transitions
        res.parents = parents
        res.store = store
        res.seconds = time.perf_counter() - t0
        res.max_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        return res

    def _prop(self, name: str) -> Property:
        return next(p for p in self.props if p.name == name)

    def _terminal(self, k: int, s: GState, found: dict[str, Violation]) -> None:
        kinds = {p.kind: p for p in self.props}
        if "deadlock" in kinds and kinds["deadlock"].name not in found:
            blocked = blocked_threads(self.m, s)
            if blocked:
                names = ", ".join(f"vehicle {a} at {self.m.behaviors[t[0]].states[t[1]].name}"
                                  for a, t in blocked)
                found[kinds["deadlock"].name] = Violation(
                    kinds["deadlock"], k, None, f"no step is possible; blocked: {names}")
        if "orphan" in kinds and kinds["orphan"].name not in found:
            orphans = orphans_in(self.m, s)
            if orphans:
                found[kinds["orphan"].name] = Violation(
                    kinds["orphan"], k, None, "never received: " + "; ".join(orphans))

    @staticmethod
    def _ag_ef(store: list[GState], succ: list[list[int]], p: Property) -> int | None:
        """The first state (in BFS order) from which no p-state is reachable, if any."""
        n = len(store)
        preds: list[list[int]] = [[] for _ in range(n)]
        for i, out in enumerate(succ):
            for j in out:
                preds[j].append(i)
        good = bytearray(n)
        stack = []
        assert p.pred is not None
        for i, s in enumerate(store):
            if p.pred(s):
                good[i] = 1
                stack.append(i)
        while stack:
            j = stack.pop()
            for i in preds[j]:
                if not good[i]:
                    good[i] = 1
                    stack.append(i)
        for i in range(n):
            if not good[i]:
                return i
        return None


def verify(model: Model, sem: Semantics, props: list[Property], opts: Options) -> tuple[Result, Explorer]:
    ex = Explorer(model, sem, props, opts)
    return ex.run(), ex


__all__ = ["Any", "Explorer", "Options", "Result", "Violation", "verify"]
