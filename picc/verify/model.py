"""What the verifier computes once from a :class:`~picc.runtime.ir.ProgramTable`:
live frame slots per state (frames are normalised by clearing dead slots),
inert states (threads that only emit commands forever, such as
``Leader = 'drive . Leader``), committed states (past a ``True`` arm of a match),
and the automata's discrete skeleton.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final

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
    Lit,
    Match,
    Op,
    ProgramTable,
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

# commands that write vehicle state: they are not inert
STATEFUL_COMMANDS = frozenset({"set_ldr"})

# an operation's class as a number (:func:`op_kinds`): the successor function
# and the future analysis dispatch on it instead of testing isinstance in turn
K_NONE: Final = 0
K_TAU: Final = 1
K_BCAST: Final = 2
K_AFTER: Final = 3
K_COMMAND: Final = 4
K_QUERY: Final = 5
K_SERVICE: Final = 6
K_SIGOUT: Final = 7
K_SIGIN: Final = 8
K_FRESH: Final = 9
K_FORK: Final = 10
K_SELECT: Final = 11
K_MATCH: Final = 12
K_CALL: Final = 13
K_SEND: Final = 14
K_RECV: Final = 15
K_BRECV: Final = 16
K_REPLICATE: Final = 17
K_END: Final = 18
_KINDS: dict[type, int] = {
    Tau: K_TAU, Bcast: K_BCAST, After: K_AFTER, Command: K_COMMAND, Query: K_QUERY,
    Service: K_SERVICE, SigOut: K_SIGOUT, SigIn: K_SIGIN, Fresh: K_FRESH, Fork: K_FORK,
    Select: K_SELECT, Match: K_MATCH, Call: K_CALL, Send: K_SEND, Recv: K_RECV, BRecv: K_BRECV,
    Replicate: K_REPLICATE, End: K_END}


def op_kinds(behaviors: Mapping[str, BehaviorTable]) -> tuple[dict[str, list[Any]],
                                                              dict[str, list[int]]]:
    """Per behavior state: its operation, and that operation's kind (``K_*``;
    the operation classes have no subclasses, so a kind is exactly an
    isinstance test)."""
    ops = {b: [st.op for st in bt.states] for b, bt in behaviors.items()}
    return ops, {b: [_KINDS.get(type(op), K_NONE) for op in xs] for b, xs in ops.items()}


def _slots(ops: tuple[object, ...]) -> set[int]:
    return {o for o in ops if isinstance(o, int) and not isinstance(o, bool)}


def uses_defs_succ(op: Op) -> tuple[set[int], set[int], tuple[int, ...]]:
    """Slots an operation reads, slots it writes, its successors in the same frame."""
    if isinstance(op, Send):
        return {op.chan} | _slots(op.args), set(), (op.next,)
    if isinstance(op, Recv):
        return {op.chan}, set(op.binds), (op.next,)
    if isinstance(op, Bcast):
        return _slots(op.args), set(), (op.next,)
    if isinstance(op, BRecv):
        return set(), set(op.binds), (op.next,)
    if isinstance(op, Command):
        return _slots(op.args), set(), (op.next,)
    if isinstance(op, Query):
        return set(), set(op.binds), (op.next,)
    if isinstance(op, Service):
        return {op.reply} | _slots(op.args), set(), (op.next,)
    if isinstance(op, (SigOut, SigIn, Tau, After)):
        return set(), set(), (op.next,)
    if isinstance(op, Fresh):
        return set(), set(op.slots), (op.next,)
    if isinstance(op, Fork):
        return set(), set(), op.branches
    if isinstance(op, Replicate):
        if op.target is None:
            return set(), set(), (op.guard,)
        return _slots(op.args), set(), ()
    if isinstance(op, Match):
        used = _slots((op.subject,)) | _slots(tuple(a for a, _ in op.arms))
        succ = tuple(t for _, t in op.arms) + ((op.default,) if op.default is not None else ())
        return used, set(), succ
    if isinstance(op, Select):
        return set(), set(), op.branches
    if isinstance(op, Call):
        return _slots(op.args), set(), ()
    return set(), set(), ()


@dataclass
class BehaviorInfo:
    table: BehaviorTable
    live: list[frozenset[int]] = field(default_factory=list)
    inert: list[bool] = field(default_factory=list)
    committed: list[bool] = field(default_factory=list)
    def_of: list[str] = field(default_factory=list)       # state -> definition name
    server: list[bool] = field(default_factory=list)      # entry input of a server loop
    # waits for a signal that only guards assumed never to fire emit
    # (``--assume-never``): idle by assumption; set by Model.assume_never
    awaits_never: list[bool] = field(default_factory=list)


class Model:
    """The program table plus the static facts the explorer needs."""

    def __init__(self, table: ProgramTable) -> None:
        self.table = table
        self.behaviors = table.behaviors
        self.info: dict[str, BehaviorInfo] = {}
        for name, bt in table.behaviors.items():
            self.info[name] = BehaviorInfo(bt)
        for name, bi in self.info.items():
            self._definitions_of(bi)
            self._liveness(bi)
        self._inert()
        self._committed()
        self._servers()
        self.bcasts = self._reach(lambda b, op: isinstance(op, Bcast))
        self.auto_vars = {a: t.variables for a, t in table.automata.items()}
        self.escapes = self._escapes()
        self._reach_cache: dict[tuple[str, int], frozenset[int]] = {}
        self.assume_never(frozenset())

    def assume_never(self, never: frozenset[str]) -> None:
        """The instance assumes that the guarded transitions emitting a signal
        of ``never`` do not fire: a thread waiting for a signal that only those
        transitions emit (at a signal input, or a choice with such a branch)
        waits for an event that never comes by assumption, and counts as idle,
        like a listener, in the terminal-state checks."""
        self.never = never
        on = {e for a in self.table.automata.values() for m in a.modes.values()
              for tr in m.transitions
              if not (tr.signal is None and never.intersection(tr.emits)) for e in tr.emits}
        dead = never - on
        for bi in self.info.values():
            states = bi.table.states

            def waits(op: Op) -> bool:
                return isinstance(op, SigIn) and op.name in dead

            bi.awaits_never = [bool(dead) and (waits(st.op) or isinstance(st.op, Select) and any(
                waits(states[b].op) for b in st.op.branches)) for st in states]
        self._dead: dict[tuple[str, int, int], tuple[int, ...]] = {}

    # ----------------------------------------------------------- analyses
    @staticmethod
    def _definitions_of(bi: BehaviorInfo) -> None:
        entries = sorted((d.entry, d.name) for d in bi.table.definitions.values())
        n = len(bi.table.states)
        bi.def_of = [""] * n
        for k, (start, dname) in enumerate(entries):
            end = entries[k + 1][0] if k + 1 < len(entries) else n
            for s in range(start, end):
                bi.def_of[s] = dname

    @staticmethod
    def _liveness(bi: BehaviorInfo) -> None:
        states = bi.table.states
        facts = [uses_defs_succ(s.op) for s in states]
        live: list[set[int]] = [set(u) for u, _, _ in facts]
        changed = True
        while changed:
            changed = False
            for i in range(len(states) - 1, -1, -1):
                used, defined, succ = facts[i]
                new = set(used)
                for j in succ:
                    new |= live[j] - defined
                if new != live[i]:
                    live[i] = new
                    changed = True
        bi.live = [frozenset(s) for s in live]

    def _succ_global(self, beh: str, st: int) -> list[tuple[str, int]]:
        op = self.behaviors[beh].states[st].op
        if isinstance(op, Call):
            b, d = op.target
            return [(b, self.behaviors[b].definitions[d].entry)]
        return [(beh, j) for j in uses_defs_succ(op)[2]]

    def _inert(self) -> None:
        """A state is inert when everything reachable from it only emits
        stateless commands, ``tau``, calls within the behavior, forks and ends."""
        bad: set[tuple[str, int]] = set()
        for b, bi in self.info.items():
            for i, s in enumerate(bi.table.states):
                op = s.op
                ok = (isinstance(op, (Tau, Fork, End, After))
                      or isinstance(op, Command) and op.name not in STATEFUL_COMMANDS
                      or isinstance(op, Call) and op.target[0] == b)
                if not ok:
                    bad.add((b, i))
        changed = True
        while changed:
            changed = False
            for b, bi in self.info.items():
                for i in range(len(bi.table.states)):
                    if (b, i) in bad:
                        continue
                    if any(t in bad for t in self._succ_global(b, i)):
                        bad.add((b, i))
                        changed = True
        for b, bi in self.info.items():
            bi.inert = [(b, i) not in bad for i in range(len(bi.table.states))]

    def _committed(self) -> None:
        """States reachable (within the behavior) from a match arm on ``True``."""
        for b, bi in self.info.items():
            seen: set[int] = set()
            stack: list[int] = []
            for s in bi.table.states:
                if isinstance(s.op, Match):
                    stack.extend(t for pat, t in s.op.arms if pat == Lit(True))
            while stack:
                i = stack.pop()
                if i in seen:
                    continue
                seen.add(i)
                for bb, j in self._succ_global(b, i):
                    if bb == b:
                        stack.append(j)
            # an inert state is frozen by the verifier and left out of the
            # Promela export: it counts as gone, like the final 0
            bi.committed = [i in seen and not isinstance(bi.table.states[i].op, End)
                            and not bi.inert[i] for i in range(len(bi.table.states))]

    def _servers(self) -> None:
        """Entry states of server loops: a definition ``D`` whose entry is an
        input and from whose every state, within the behavior, ``D``'s entry
        can be reached again, with no end, fork, replication, role change or
        match without a default on the way (``Lock(l) = l . l . Lock(l)``, or a
        session served through several definitions and back, each wait of it
        with a timeout or not).  A thread waiting there is idle, like a
        replicated listener; a thread stopped anywhere else in the loop is not."""
        for b, bi in self.info.items():
            bi.server = [False] * len(bi.table.states)
            states = bi.table.states
            for d in bi.table.definitions.values():
                if not isinstance(states[d.entry].op, (Recv, BRecv, SigIn)):
                    continue
                body: set[int] = set()
                stack = [d.entry]
                ok = True
                while stack:
                    i = stack.pop()
                    if i in body:
                        continue
                    body.add(i)
                    op = states[i].op
                    if (isinstance(op, (End, Fork, Replicate)) or isinstance(op, Match) and op.default is None
                            or isinstance(op, Call) and op.target[0] != b):
                        ok = False
                        break
                    stack.extend(j for _, j in self._succ_global(b, i))
                if not ok:
                    continue
                # every state of the body reaches the entry again (the entry is
                # an input, so it has a successor, and the loop closes)
                back = {d.entry}
                changed = True
                while changed:
                    changed = False
                    for i in body - back:
                        if any(j in back for _, j in self._succ_global(b, i)):
                            back.add(i)
                            changed = True
                if back == body:
                    bi.server[d.entry] = True

    def _reach(self, pred: object) -> dict[str, list[bool]]:
        """Per state: can a thread there (or a copy it spawns) reach an
        operation satisfying ``pred(behavior, op)``?"""
        hit: set[tuple[str, int]] = set()
        for b, bi in self.info.items():
            for i, st in enumerate(bi.table.states):
                if pred(b, st.op):                                    # type: ignore[operator]
                    hit.add((b, i))
        changed = True
        while changed:
            changed = False
            for b, bi in self.info.items():
                for i, st in enumerate(bi.table.states):
                    if (b, i) in hit:
                        continue
                    succ = list(self._succ_global(b, i))
                    op = st.op
                    if isinstance(op, Replicate):
                        gb = op.target[0] if op.target is not None else b
                        succ.append((gb, op.guard))
                    if any(t in hit for t in succ):
                        hit.add((b, i))
                        changed = True
        return {b: [(b, i) in hit for i in range(len(bi.table.states))]
                for b, bi in self.info.items()}

    def _escapes(self) -> dict[str, list[frozenset[int]]]:
        """Per state: the frame slots whose value may yet be put in a message
        (an output's or a broadcast's arguments), following the value through
        calls, forks and replicated copies; a binding input, query or ``new``
        ends the slot's old value.  A name in no such slot never leaves the
        threads that hold it (used by :mod:`picc.verify.por`)."""
        return self.slot_flow(lambda op: _slots(op.args) if isinstance(op, (Send, Bcast))
                              else set())

    def slot_flow(self, seed: Callable[[Op], set[int]]) -> dict[str, list[frozenset[int]]]:
        """Per state: the frame slots whose value may yet reach a use that
        ``seed(op)`` names (the slots an operation uses that way), following
        the value through calls, forks and replicated copies; a binding input,
        query or ``new`` ends the slot's old value."""
        esc: dict[tuple[str, int], set[int]] = {
            (b, i): set() for b, bi in self.info.items() for i in range(len(bi.table.states))}

        def mapped(tbeh: str, entry: int, args: tuple[object, ...]) -> set[int]:
            inner = esc[(tbeh, entry)]
            return {a for j, a in enumerate(args)
                    if j in inner and isinstance(a, int) and not isinstance(a, bool)}

        changed = True
        while changed:
            changed = False
            for b, bi in self.info.items():
                for i, st in enumerate(bi.table.states):
                    op = st.op
                    new: set[int]
                    if isinstance(op, Call):
                        tb, td = op.target
                        new = mapped(tb, self.behaviors[tb].definitions[td].entry, op.args)
                    elif isinstance(op, Replicate):
                        if op.target is None:
                            new = set(esc[(b, op.guard)])
                        else:
                            new = mapped(op.target[0], op.guard, op.args)
                    else:
                        _, defined, succ = uses_defs_succ(op)
                        new = set()
                        for j in succ:
                            new |= esc[(b, j)]
                        new -= defined
                        new |= seed(op)
                    if not new <= esc[(b, i)]:
                        esc[(b, i)] |= new
                        changed = True
        return {b: [frozenset(esc[(b, i)]) for i in range(len(bi.table.states))]
                for b, bi in self.info.items()}

    # ----------------------------------------------------------- helpers
    def reach_within(self, beh: str, st: int) -> frozenset[int]:
        """The states of ``beh`` a thread at ``st`` may reach without leaving
        the behavior (calls within it followed)."""
        key = (beh, st)
        hit = self._reach_cache.get(key)
        if hit is None:
            seen: set[int] = set()
            todo = [st]
            while todo:
                i = todo.pop()
                if i in seen:
                    continue
                seen.add(i)
                todo.extend(j for b, j in self._succ_global(beh, i) if b == beh)
            hit = self._reach_cache[key] = frozenset(seen)
        return hit

    def normalise(self, beh: str, st: int, frame: tuple[object, ...]) -> tuple[object, ...]:
        """The frame with its dead slots cleared."""
        key = (beh, st, len(frame))
        dead = self._dead.get(key)
        if dead is None:
            live = self.info[beh].live[st]
            dead = self._dead[key] = tuple(i for i in range(len(frame)) if i not in live)
        for i in dead:
            if frame[i] is not None:
                f = list(frame)
                for j in dead:
                    f[j] = None
                return tuple(f)
        return frame

    def state_label(self, beh: str, st: int) -> tuple[str, str, int]:
        """(definition, state name, spec line) of a state."""
        s = self.behaviors[beh].states[st]
        return self.info[beh].def_of[st], s.name, s.line
