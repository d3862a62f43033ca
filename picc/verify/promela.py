"""Export an instance to Promela, so that SPIN checks it independently.

The model follows the verifier's semantics (``picc/verify/step.py``):

* **values** are ``int`` (``short`` in a process): 0 none, 1 False, 2 True,
  ``10 + a`` vehicle ``a``, ``100 + c`` the channel whose SPIN channel
  number is ``c``.  Channels travel inside messages of other channels:
  Promela's channels of channels carry the π-calculus's mobility.
  ``(new x)`` takes the next channel of the vehicle's pool of rendezvous
  channels (``NPER`` each, ``NPOOL`` in all; running out is an assertion
  failure that says so).  A frame slot picc's canonical form clears (dead at
  the thread's state) is set to 0 in the step that makes it dead, and a
  receive's scratch variables once it has used them: values nobody reads
  again keep no states apart.
* **threads** are processes: one proctype per behavior whose labels are the
  behavior's states; a call within the behavior is a ``goto`` with a new
  frame, ``||`` and replication ``run`` new processes, a call into another
  behavior's entry changes ``role[me]`` (and the automaton) and runs it.
  Point-to-point communication is rendezvous on the channel, routed by peer
  table as picc routes it: peer tables are kept (``peer[]``) and a message
  names the vehicle it is for -- the sender's own, or the sender's peer of
  the channel -- which the receive matches (``eval(me)``).
* **broadcast** is delivered in one step, as in picc: a process whose thread
  waits on ``r`` -- an input, a choice with ``r`` branches, a replicated
  ``!r`` -- is registered as a listener of its vehicle (``bc_reg[_pid]``) in
  the atomic step that brings it there; the broadcast marks every listener
  of the vehicles it reaches as owing a take (``bc_elig``, counted in
  ``bc_pend``) and leaves the message in a buffer; each takes it by the
  first of its branches the message fits (a choice commits), or leaves it.
  While takes are owed, every step that does not commute with them waits
  (another broadcast, a synchronisation, a crash, a tick, a lost offer, a
  step into a committed state): so the deliveries are one step with the
  broadcast, a listener going on to another ``r`` is ready for the next
  broadcast, and steps on a process's own variables keep SPIN's
  partial-order reduction.  Nobody listening, the message is lost.
* **automata** keep their discrete skeleton: ``mode[v]``, leader variables,
  latched output signals; a signal fires its transition at once, a guarded
  transition fires at any time (a process per vehicle), ``become`` switches.
* **environment**: commands are ``skip`` (``set_ldr`` writes ``ldr[v]``),
  ``get_id``/``get_ldr`` read the state, ``join_ok`` is answered by a process
  following the join rule.
* **start-up**: no communication before every vehicle has done its local
  start-up steps (``timeout`` in ``init``), as in the verifier; a choice, a
  delay, a timed replication's tick and a query with several answers wait
  for the start-up's end too (picc's start-up takes a thread's step only
  when it is the thread's one way on).
* **committed threads**: ``committed[v]`` counts vehicle v's threads in
  committed states; it changes in the same atomic step as the operation that
  moves the thread.  A rendezvous passes control to the receiver, so a
  sender's change travels in the message (its last two fields: the sending
  vehicle and the change) and the receiver applies it in the atomic step that
  takes the message — a lock released with ``'rel`` is free only once its
  holder is no longer committed.
* **properties**: *invalid end state* is a deadlock: ``end`` labels sit
  wherever picc's model counts a waiting thread as idle — replicated
  listeners and server loops at their entry, whatever the entry waits on (a
  point-to-point input, a broadcast input ``r(...)``, an automaton signal) —
  and on the environment's processes; inert threads such as ``Leader =
  'drive . Leader`` are left out, as the verifier freezes them.  ``assert``
  fails on a vehicle with two committed threads (exclusive_cooperation), on
  a dropped signal and, in a state where nothing can move (``timeout``), on
  an output or a service request left waiting (no_orphan_message).  Which
  assertions a run checks is the global ``chk`` (bits ``CHECK_EXCLUSIVE``,
  ``CHECK_ORPHAN``; all by default), which pan reads from the environment
  variable ``PICC_CHECK``: one pan checks each property in a run of its own.
* **faults**: with ``loss`` a broadcast may skip any vehicle and an output to
  another vehicle (peer tables, ``peer[]``) may be lost for good; with
  ``crash`` a process ``Crash`` stops any set of vehicles after some step of
  the model (``moved``), and each vehicle's processes are blocks left by an
  ``unless`` escape once ``crashed[me]`` (docs/verifier.md says why this is
  picc's model of a crash, terminal states included).
* **timed replication** ``!after(t) . P``: a copy starts while ``inb<r>[me]``,
  the vehicle's count of threads inside P, is 0; it runs in the
  replication's own process, which comes back when the copy's thread ends
  (a thread inside P is never left out as inert: it runs to its end, which
  the next copy waits for).
* **events**: every step that shows in the π-calculus prints ``@E ...``
  (see :mod:`picc.verify.trail`), so a trail replayed with ``spin -t`` can be
  matched against picc's model.
"""

from __future__ import annotations

from collections.abc import Callable

from picc.runtime.ir import (
    After,
    Bcast,
    BRecv,
    Call,
    Command,
    End,
    Fork,
    Fresh,
    Lit,
    Match,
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
from picc.runtime.kinds import receive_kinds
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.step import JOIN_SERVICES

# bits of the model's ``chk``: which assertions a run of pan checks
CHECK_EXCLUSIVE = 1
CHECK_ORPHAN = 2
CHECK_STUCK = 4


# a thread comes to a committed state (asserted by exclusive_cooperation)
_INC = "committed[me]++; "

# kind codes in messages (KIND(v) in the model): what picc.runtime.kinds needs
_KIND_CODE = {"bool": "1", "vehicle": "2", "chan": "3"}


class ExportError(ValueError):
    """The spec uses something the Promela export does not carry over; says what."""


def _ident(s: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in s)


class _Exporter:
    def __init__(self, table: ProgramTable, inst: Instance, services: str, pool: int,
                 faults: frozenset[str] = frozenset()) -> None:
        self.t = table
        self.m = Model(table)
        self.m.assume_never(inst.never)
        self.inst = inst
        self.services = services
        self.pool = pool
        self.nv = len(inst.vehicles)
        self.roles = {b: i + 1 for i, b in enumerate(sorted(table.behaviors))}
        self.modes: dict[tuple[str, str], int] = {}
        for a in sorted(table.automata):
            for md in table.automata[a].modes:
                self.modes[(a, md)] = len(self.modes) + 1
        self.signals = sorted({s for at in table.automata.values() for s in at.outputs}
                              | {s for bt in table.behaviors.values() for s in bt.signals_in})
        self.vars = sorted({v for at in table.automata.values() for v in at.variables})
        self.arity = max([1] + [len(st.op.args) for bt in table.behaviors.values()
                                for st in bt.states if isinstance(st.op, (Send, Bcast))]
                         + [len(st.op.binds) for bt in table.behaviors.values()
                            for st in bt.states if isinstance(st.op, (Recv, BRecv))])
        self.nslots = {b: max([1] + [len(d.slots) for d in bt.definitions.values()])
                       for b, bt in table.behaviors.items()}
        self.out: list[str] = []
        self.kinds = receive_kinds(table)
        self.faults = faults
        self.crash = "crash" in faults
        # with crash: every step of the model sets ``moved`` (a crash needs a step before it)
        self.tk = "moved = 1; " if self.crash else ""
        # timed replications (!after(t) . P): a copy starts only while no
        # thread of the vehicle is inside P's states (picc.verify.step._tick);
        # ``inb<r>[v]`` counts vehicle v's threads inside site r's body
        self.bodies: list[tuple[str, frozenset[int]]] = []
        self.site: dict[tuple[str, int], int] = {}
        for b in sorted(table.behaviors):
            for i, st in enumerate(self.m.behaviors[b].states):
                if isinstance(st.op, Replicate):
                    gbeh = b if st.op.target is None else st.op.target[0]
                    gop = self.m.behaviors[gbeh].states[st.op.guard].op
                    if isinstance(gop, After):
                        self.site[(b, i)] = len(self.bodies)
                        self.bodies.append((gbeh, self.m.reach_within(gbeh, gop.next)))
        # broadcast listeners: threads at a state ready on ``r`` (an input, a
        # choice with an ``r`` branch, a replicated ``!r``); with broadcasts
        # and listeners, the model delivers a broadcast as the module doc says
        self.listening = {b: [self._listens(b, st.op) for st in self.m.behaviors[b].states]
                          for b in sorted(table.behaviors)}
        # routing by peer table (docs/semantics.md): an output reaches a local
        # receiver, or one on the vehicle its sender's peer table names
        self.route = self.nv > 1
        self.peer_tables = self.route or "loss" in faults
        self.bc = (any(any(v) for v in self.listening.values())
                   and any(isinstance(st.op, Bcast) for bt in self.m.behaviors.values()
                           for st in bt.states))

    def _listens(self, beh: str, op: object) -> bool:
        if isinstance(op, Select):
            return any(isinstance(self.m.behaviors[beh].states[b].op, BRecv) for b in op.branches)
        if isinstance(op, Replicate):
            gbeh = beh if op.target is None else op.target[0]
            return isinstance(self.m.behaviors[gbeh].states[op.guard].op, BRecv)
        return isinstance(op, BRecv)

    # ------------------------------------------------------------ helpers
    def emit(self, line: str = "") -> None:
        self.out.append(line)

    def var(self, name: str) -> str:
        return "lv_" + _ident(name.replace("'", "_p"))

    def operand(self, o: object) -> str:
        if isinstance(o, Lit):
            return "2" if o.value else "1"
        return f"f{o}"

    def frame_args(self, beh: str, frame: list[str]) -> str:
        n = self.nslots[beh]
        vals = (frame + ["0"] * n)[:n]
        return ", ".join(vals)

    def committed(self, beh: str, st: int) -> bool:
        return self.m.info[beh].committed[st]

    def delta(self, beh: str, src: int | None, dst: int | None) -> int:
        """How a thread going from src to dst (None: gone) changes its vehicle's
        count of committed threads."""
        a = src is not None and self.committed(beh, src)
        b = dst is not None and self.committed(beh, dst)
        return int(b) - int(a)

    def move(self, beh: str, src: int | None, dst: int | None) -> str:
        """Bookkeeping of committed threads when a thread goes from src to dst;
        placed in the same atomic step as the operation that moves the thread."""
        d = self.delta(beh, src, dst)
        if d < 0:
            return "committed[me]--; "
        if d > 0:
            return _INC + self.excl("committed[me] <= 1")
        return ""

    def body_delta(self, beh: str, src: int | None, dst: int | None) -> list[tuple[int, int]]:
        """How a thread going from src to dst (None: gone) changes the count of
        threads inside each timed replication's body: [(site, change)]."""
        out = []
        for r, (gbeh, body) in enumerate(self.bodies):
            if gbeh == beh:
                d = int(dst is not None and dst in body) - int(src is not None and src in body)
                if d:
                    out.append((r, d))
        return out

    def inside(self, beh: str, src: int | None, dst: int | None) -> str:
        """The body counters' bookkeeping of that move (picc's thread, not the
        process: a thread gone inert stays where it is in picc's state)."""
        return "".join(f"inb{r}[me] = inb{r}[me] + {d}; "
                       for r, d in self.body_delta(beh, src, dst))

    def no_inside(self, beh: str, src: int, dst: int) -> None:
        """A sender's move must not change a body counter: the rendezvous hands
        control to the receiver, and only the committed change travels in the
        message."""
        if self.body_delta(beh, src, dst):
            st = self.m.behaviors[beh].states[src]
            raise ExportError(f"{beh}.{st.name} (line {st.line}): an output that enters or "
                              "leaves a timed replication's body is not exported to Promela")

    @staticmethod
    def excl(cond: str) -> str:
        return f"assert(!(chk & {CHECK_EXCLUSIVE}) || {cond}); "

    @staticmethod
    def orphan() -> str:
        return f"assert(!(chk & {CHECK_ORPHAN})); "

    def pad(self, vals: list[str]) -> str:
        return ", ".join((vals + ["0"] * self.arity)[: self.arity])

    def answer(self, v: str) -> str:
        """A service answer: one boolean, from the environment (sender 0)."""
        return f"1, {self.pad(['1'])}, {self.pad([v])}, 0, 0{self.tail_fields('0', 'me')}"

    def kind_of(self, v: str) -> str:
        return "1" if v in ("1", "2") else ("0" if v == "0" else f"KIND({v})")

    def message(self, vals: list[str], delta: int, listen: str = "0", to: str = "me") -> str:
        """A message: the values, the sending vehicle and the change of its
        committed count, which the receiver applies in the step that takes it
        (a rendezvous passes control to the receiver: a change the sender made
        after the send would let a third process run in between); with
        broadcasts, the sender's change of listening too (:meth:`send_listen`)."""
        kinds = [self.kind_of(v) for v in vals]
        return (f"{len(vals)}, {self.pad(kinds)}, {self.pad(vals)}, me, {delta}"
                f"{self.tail_fields(listen, to)}")

    def offers(self, chan: str, vals: list[str], delta: int, listen: str) -> list[str]:
        """The sends of an output on ``chan`` (a chan variable): to a receiver
        on the sender's vehicle, or (routing) to one on the vehicle the
        sender's peer table names for the channel."""
        out = [f"{chan} ! {self.message(vals, delta, listen)}"]
        if self.route:
            out.append(f"{chan} ! {self.message(vals, delta, listen, f'peer[me * NCH + {chan}]')}")
        return out

    def tail_fields(self, listen: str, to: str) -> str:
        """The fields after the committed change: with broadcasts, the
        sender's change of listening; with crash or broadcasts, a guard: the
        sender puts ``bc_pend > 0`` (0 with crash alone) and a receive takes
        the message only as ``eval(2 * bc_elig[_pid] + 4 * crashed[me])`` --
        so nothing synchronises while copies of a broadcast are owed, nor on
        a crashed vehicle (whose process may still sit at a receive until
        its ``unless`` escape is scheduled).  With routing, first the vehicle
        the message is for (``to``), which a receive matches as ``eval(me)``."""
        out = f", {to}" if self.route else ""
        out += f", {listen}" if self.bc else ""
        if self.crash or self.bc:
            out += ", (bc_pend > 0)" if self.bc else ", 0"
        return out

    def receive_tail(self) -> str:
        out = ", eval(me)" if self.route else ""
        out += ", rg" if self.bc else ""
        terms = (["2 * bc_elig[_pid]"] if self.bc else []) + (
            ["4 * crashed[me]" if self.bc else "crashed[me]"] if self.crash else [])
        if terms:
            out += f", eval({' + '.join(terms)})"
        return out

    def nfields(self) -> int:
        return (2 * self.arity + 3 + int(self.route) + int(self.bc)
                + int(self.crash or self.bc))

    def fields(self, beh: str, st: int) -> str:
        """The receive of a message by the input at state ``st``: the count
        and the kinds its uses need are constants, so a message that does not
        fit is never taken (:mod:`picc.runtime.kinds`, as the runtime checks
        it)."""
        need = self.kinds.get((beh, st), ())
        head = [str(len(need))] + [_KIND_CODE.get(need[k], "_") if k < len(need) else "_"
                                   for k in range(self.arity)]
        return (", ".join(head + [f"m{k}" for k in range(self.arity)] + ["ra", "rd"])
                + self.receive_tail())

    def fit_test(self, beh: str, st: int) -> str:
        """Whether a message received into variables fits the input at ``st``."""
        need = self.kinds.get((beh, st), ())
        conds = [f"mn == {len(need)}"] + [f"mk{k} == {_KIND_CODE[w]}"
                                          for k, w in enumerate(need) if w in _KIND_CODE]
        return " && ".join(conds)

    @staticmethod
    def binds_into(binds: tuple[int, ...], prefix: str = "f") -> str:
        return "".join(f"{prefix}{b} = m{k}; " for k, b in enumerate(binds))

    def peers(self, chan: str | None) -> str:
        """The peer tables a message across vehicles updates (as the
        verifier's), which say whether an output goes to another vehicle.
        Receiving from vehicle s makes s the receiver's peer of the channel
        (``chan``; None for a broadcast) and of every channel among the values;
        a point-to-point offer also makes the receiver the sender's peer of
        those values, a broadcast does not (it is no offer to anyone)."""
        if not self.peer_tables:
            return ""
        code = "if :: ra != 0 && ra != me -> "
        if chan is not None:
            code += f"peer[me * NCH + {chan}] = ra; "
        for k in range(self.arity):
            back = "" if chan is None else f"peer[ra * NCH + m{k} - 100] = me "
            code += (f"if :: m{k} >= 100 -> peer[me * NCH + m{k} - 100] = ra; "
                     f"{back}:: else fi; ")
        return code + ":: else fi; "

    def free(self, join: str = "", code: str | None = None) -> str:
        """``bc_pend == 0`` (after ``join``) for a step that must wait while
        copies of a broadcast are owed -- with ``code``, only if the step
        increments its vehicle's committed count (whose assertion must not
        see a state between a broadcast and its deliveries); "" else."""
        if not self.bc or (code is not None and _INC not in code):
            return ""
        return f"{join}bc_pend == 0"

    def gate(self, code: str) -> str:
        """The guard that opens an atomic step running ``code`` (see :meth:`free`)."""
        f = self.free("", code)
        return f"{f} -> " if f else ""

    def adjust(self) -> str:
        code = ("committed[ra] = committed[ra] + rd; " + self.tk
                + self.excl("rd <= 0 || committed[ra] <= 1"))
        if self.bc:
            code += ("if :: rg > 0 -> bc_reg[rg - 1] = ra :: rg < 0 -> bc_reg[-rg - 1] = 0 "
                     ":: else fi; rg = 0; ")
        return code

    # ------------------------------------------------------------ broadcast delivery
    def take(self, chain: str) -> str:
        """The atomic step in which a listener takes its copy of a broadcast
        (it owes one while ``bc_elig[_pid]``): the message from the buffer
        into ``mn``, ``mk<k>``, ``m<k>``, ``ra``, then ``chain`` (which ends
        with :meth:`took`)."""
        read = ("mn = bc_n; " + "".join(f"mk{k} = bc_k[{k}]; m{k} = bc_v[{k}]; "
                                        for k in range(self.arity)) + "ra = bc_from; ")
        return f"atomic {{ bc_elig[_pid] -> {read}bc_pend--; {chain} }}"

    def took(self) -> str:
        """The end of a take: the last one clears the buffer and checks every
        vehicle's committed count (a state between two takes is none of
        picc's), then the message's variables are cleared."""
        clear = ("bc_n = 0; " + "".join(f"bc_k[{k}] = 0; bc_v[{k}] = 0; "
                                        for k in range(self.arity)) + "bc_from = 0; ")
        check = self.excl(" && ".join(f"committed[{v}] <= 1" for v in range(1, self.nv + 1)))
        return (f"if :: bc_pend == 0 -> {clear}{check}:: else fi; "
                "mn = 0; " + "".join(f"mk{k} = 0; m{k} = 0; " for k in range(self.arity))
                + "ra = 0; bc_elig[_pid] = 0; ")

    def delivered(self, binds: str, mv: str, jump: str) -> str:
        """A listener took the broadcast: the values bound, peer tables, the
        step's bookkeeping ``mv`` without its own committed assertion (the
        last take checks every vehicle, :meth:`took`), then ``jump``."""
        mv = mv.replace(self.excl("committed[me] <= 1"), "")
        return f"{binds}{self.peers(None)}{mv}{self.tk}{self.took()}{jump}"

    def first_fit(self, beh: str, inputs: list[int], arm: Callable[[int], str],
                  otherwise: str) -> str:
        """Code that takes the first of the broadcast inputs at ``inputs``
        the message fits (``arm(state)``: what taking it does), else
        ``otherwise`` (a listener the message does not fit does not take it)."""
        code = otherwise
        for st in reversed(inputs):
            code = f"if :: {self.fit_test(beh, st)} -> {arm(st)} :: else -> {code} fi"
        return code

    def print_sync(self, chan: str) -> str:
        fmt = " %d" * (self.arity + 3)
        vals = ", ".join(["ra", "me", chan] + [f"m{k}" for k in range(self.arity)])
        return f'printf("@E send{fmt}\\n", {vals}); '

    def print_event(self, kind: str, vals: list[str]) -> str:
        fmt = " %d" * (len(vals) + 1)
        return f'printf("@E {kind}{fmt}\\n", {", ".join(["me"] + vals)}); '

    def frozen(self, beh: str, st: int) -> bool:
        """Whether a thread at ``st`` is left out: an inert state (it only loops,
        and the verifier freezes it), but not one inside a timed replication's
        body, where the thread still steps and ends, and only then may the
        replication start its next copy (as :class:`picc.verify.step.Semantics`
        has it)."""
        return (self.m.info[beh].inert[st]
                and not isinstance(self.m.behaviors[beh].states[st].op, End)
                and not any(b == beh and st in body for b, body in self.bodies))

    def dest(self, beh: str, dst: int) -> tuple[int | None, str]:
        """Where a thread goes on at ``dst``: a frozen state ends the process."""
        if self.frozen(beh, dst):
            return None, "goto END"
        return dst, f"goto S{dst}"

    def step(self, beh: str, src: int, dst: int) -> tuple[str, str]:
        """(bookkeeping inside the step's atomic block, the jump after it)."""
        target, jump = self.dest(beh, dst)
        return (self.move(beh, src, target) + self.inside(beh, src, dst)
                + self.listen_move(beh, src, target) + self.forget(beh, target)), jump

    def forget(self, beh: str, dst: int | None) -> str:
        """The frame slots dead at ``dst`` (every slot when the thread ends:
        None) set to 0, in the step that brings the thread there: picc's
        canonical form clears them, and a value nobody reads again would keep
        states apart that picc merges."""
        live = frozenset() if dst is None else self.m.info[beh].live[dst]
        return "".join(f"f{k} = 0; " for k in range(self.nslots[beh]) if k not in live)

    def scratch(self) -> str:
        """The message's variables cleared once a receive has used them."""
        return "ra = 0; rd = 0; " + "".join(f"m{k} = 0; " for k in range(self.arity))

    def listens(self, beh: str, st: int | None) -> bool:
        return st is not None and self.bc and self.listening[beh][st]

    def listen_move(self, beh: str, src: int | None, dst: int | None) -> str:
        """A thread's process comes to listen for broadcasts (``bc_reg[_pid]``
        is its vehicle) or stops, in the atomic step that moves the thread."""
        return {1: "bc_reg[_pid] = me; ", -1: "bc_reg[_pid] = 0; "}.get(
            self.listen_change(beh, src, dst), "")

    def listen_change(self, beh: str, src: int | None, dst: int | None) -> int:
        """1 when a thread going from ``src`` to ``dst`` comes to listen for
        broadcasts, -1 when it stops, 0 when neither."""
        a, b = self.listens(beh, src), self.listens(beh, dst)
        return 1 if b and not a else -1 if a and not b else 0

    def send_delta(self, beh: str, src: int, dst: int) -> int:
        self.no_inside(beh, src, dst)
        return self.delta(beh, src, self.dest(beh, dst)[0])

    def send_listen(self, beh: str, src: int, dst: int) -> str:
        """A sender's change of listening travels in its message (as its
        committed change does) and the receiver makes it: ``_pid + 1`` comes
        to listen, ``-(_pid + 1)`` stops, 0 neither."""
        return {1: "_pid + 1", -1: "-(_pid + 1)"}.get(
            self.listen_change(beh, src, self.dest(beh, dst)[0]), "0")

    def spawn(self, beh: str, st: int, args: str, who: str = "me") -> str:
        """``run`` a process for a new thread of ``beh`` at ``st``; a listener
        is registered in the same atomic step.  Slots dead at ``st`` start as 0
        (:meth:`forget`)."""
        live = self.m.info[beh].live[st]
        args = ", ".join(a if k in live else "0" for k, a in enumerate(args.split(", ")))
        run = f"run B_{_ident(beh)}({who}, {st}, {args}); "
        if not self.listens(beh, st):
            return run
        return f"bc_p = {run}bc_reg[bc_p] = {who}; bc_p = 0; "

    def auto_start(self, auto: str | None, carry: bool) -> str:
        if auto is None or auto not in self.t.automata:
            return "mode[me] = 0; "
        at = self.t.automata[auto]
        code = ""
        for v in self.vars:
            if v not in at.variables or not carry:
                code += f"{self.var(v)}[me] = 0; "
        code += self.resets(at.initial_resets)
        return code + f"mode[me] = {self.modes[(auto, at.initial)]}; "

    def resets(self, resets: tuple[tuple[str, str], ...]) -> str:
        code = ""
        for var, src in resets:
            if src == "ldr":
                val = "ldr[me]"
            elif src in self.vars:
                val = f"{self.var(src)}[me]"
            else:
                val = "0"
            code += f"{self.var(var)}[me] = {val}; "
        return code

    def fire(self, auto: str, mode: str, tr: object) -> str:
        code = self.resets(tr.resets)                                   # type: ignore[attr-defined]
        for s in tr.emits:                                              # type: ignore[attr-defined]
            code += f"latch[me * NSIG + {self.signals.index(s)}] = 1; "
        if tr.become:                                                   # type: ignore[attr-defined]
            code += self.auto_start(tr.target, True)                    # type: ignore[attr-defined]
        else:
            code += f"mode[me] = {self.modes[(auto, tr.target)]}; "     # type: ignore[attr-defined]
        return code

    def local(self, lab: str, beh: str, i: int, dst: int, code: str, pre: str = "") -> None:
        """A step that only the thread itself takes: ``code`` and the bookkeeping
        in one atomic block, then the jump."""
        mv, jump = self.step(beh, i, dst)
        self.emit(f"{lab}: {pre}atomic {{ {self.gate(code + mv)}{code}{mv}{self.tk}skip }}; "
                  f"{jump};")

    # ------------------------------------------------------------ states
    def state(self, beh: str, i: int) -> None:
        bt = self.m.behaviors[beh]
        st = bt.states[i]
        op = st.op
        lab = f"S{i}"
        # idle waits: a server loop's entry, a wait only an assumed-away
        # guard could end (--assume-never)
        server = self.m.info[beh].server[i] or self.m.info[beh].awaits_never[i]
        end = f"end_S{i}: " if server else ""
        self.emit(f"  /* {st.name}, line {st.line} */")
        if isinstance(op, Send):
            c = f"f{op.chan}"
            vals = [self.operand(a) for a in op.args]
            _, jump = self.step(beh, i, op.next)
            opts = self.offers("cc", vals, self.send_delta(beh, i, op.next),
                               self.send_listen(beh, i, op.next))
            if "loss" in self.faults:
                # an offer to another vehicle may be lost for good: the thread waits for ever
                lost = (f"atomic {{ peer[me * NCH + cc] != 0 && peer[me * NCH + cc] != me"
                        f"{self.free(' && ')} -> "
                        f"{self.print_event('lost', [c])}{self.tk}"
                        f"assert(!(chk & {CHECK_STUCK})) }}; (false)")
                opts.append(lost)
            send = opts[0] if len(opts) == 1 else "if " + " ".join(f":: {o}" for o in opts) + " fi"
            after = self.forget(beh, self.dest(beh, op.next)[0])
            self.emit(f"{lab}: nout[me]++; started; ({c} >= 100); cc = {c} - 100; "
                      f"{send}; atomic {{ nout[me]--; cc = dead; {after}}}; {jump};")
        elif isinstance(op, Recv):
            c = f"f{op.chan}"
            mv, jump = self.step(beh, i, op.next)
            self.emit(f"{lab}: ({c} >= 100); cc = {c} - 100; {end}atomic {{ "
                      f"cc ? {self.fields(beh, i)}; {self.binds_into(op.binds)}{self.adjust()}"
                      f"{self.peers('cc')}{self.print_sync(c)}{mv}{self.scratch()}cc = dead; }}; "
                      f"{jump};")
        elif isinstance(op, BRecv):
            if not self.bc:
                # nobody broadcasts: the input waits for ever
                self.emit(f"{lab}: {end}(false);")
                return
            mv, jump = self.step(beh, i, op.next)
            arm = self.delivered(self.binds_into(op.binds), mv, jump)
            self.emit(f"{lab}: {end}" + self.take(self.first_fit(
                beh, [i], lambda _: arm, f"{self.took()}goto S{i}")) + ";")
        elif isinstance(op, Bcast):
            self.bcast(beh, i, op)
        elif isinstance(op, Command):
            code = "skip; "
            if op.name == "set_ldr" and op.args:
                code = (f"ldr[me] = {self.operand(op.args[0])}; "
                        + self.print_event("set_ldr", [self.operand(op.args[0])]))
            self.local(lab, beh, i, op.next, code)
        elif isinstance(op, Query):
            if op.name == "get_id":
                code = "".join(f"f{b} = 10 + me; " for b in op.binds)
            elif op.name == "get_ldr":
                code = "".join(f"f{b} = ldr[me]; " for b in op.binds)
            else:
                code = "".join(
                    "if " + " ".join(f":: f{b} = {10 + v}" for v in range(1, self.nv + 1)) + " fi; "
                    for b in op.binds)
                code += self.print_event("query", [f"f{b}" for b in op.binds])
            # a query with more than one answer is no start-up step (as in picc)
            several = op.name not in ("get_id", "get_ldr") and self.nv ** len(op.binds) > 1
            self.local(lab, beh, i, op.next, code, "started; " if several else "")
        elif isinstance(op, Service):
            arg = self.operand(op.args[0]) if op.args else "0"
            kind = "Svc_join" if op.name in JOIN_SERVICES and self.services == "rule" else "Svc_any"
            self.local(lab, beh, i, op.next,
                       f"nserv[me]++; run {kind}(me, {self.operand(op.reply)}, {arg}); ", "started; ")
        elif isinstance(op, SigOut):
            sig = signal_names(self.t).index(op.name)
            fired = self.print_event("sigout", [str(sig)])
            dropped = self.print_event("sigdrop", [str(sig)]) + self.orphan()
            arms = ""
            for (auto, mode), num in self.modes.items():
                trs = [tr for tr in self.t.automata[auto].modes[mode].transitions
                       if tr.signal == op.name]
                if not trs:
                    continue
                fires = " ".join(f":: {self.fire(auto, mode, tr)}{fired}" for tr in trs)
                guarded = all(tr.guard is not None or tr.guard_text for tr in trs)
                if guarded:
                    fires += f" :: {dropped}/* every guard false */"
                arms += f":: mode[me] == {num} -> if {fires} fi "
            arms += f":: else -> {dropped}/* no transition for it */ "
            self.local(lab, beh, i, op.next, f"if {arms}fi; ", "started; ")
        elif isinstance(op, SigIn):
            k = f"me * NSIG + {self.signals.index(op.name)}"
            mv, jump = self.step(beh, i, op.next)
            self.emit(f"{lab}: started; {end}atomic {{ latch[{k}] == 1{self.free(' && ', mv)} -> "
                      f"latch[{k}] = 0; "
                      f"{mv}{self.tk}}}; "
                      f"{jump};")
        elif isinstance(op, Tau):
            self.local(lab, beh, i, op.next, "")
        elif isinstance(op, After):
            # untimed: the delay may be over at any time (after the start-up)
            self.local(lab, beh, i, op.next, "", "started; ")
        elif isinstance(op, Fresh):
            code = "".join(f"assert(nfresh[me] < NPER /* pool of fresh names exhausted */); "
                           f"cc = pool[(me - 1) * NPER + nfresh[me]]; f{s} = cc; f{s} = f{s} + 100; "
                           "nfresh[me]++; "
                           for s in op.slots)
            code += self.print_event("fresh", [f"f{s}" for s in op.slots])
            self.local(lab, beh, i, op.next, code)
        elif isinstance(op, Fork):
            runs = ""
            for b in op.branches[1:]:
                runs += self.inside(beh, None, b)
                if self.frozen(beh, b):
                    continue
                frame = [f"f{k}" for k in range(self.nslots[beh])]
                runs += self.move(beh, None, b) + self.spawn(beh, b, self.frame_args(beh, frame))
            self.local(lab, beh, i, op.branches[0], runs)
        elif isinstance(op, Replicate):
            self.replicate(beh, i, op)
        elif isinstance(op, Match):
            arms = ""
            prior: list[str] = []
            subject = self.operand(op.subject)
            for pat, tgt in op.arms:
                cond = " && ".join(prior + [f"{subject} == {self.operand(pat)}"])
                mv, jump = self.step(beh, i, tgt)
                arms += f":: atomic {{ ({cond}){self.free(' && ', mv)} -> {mv}{self.tk}skip }}; {jump} "
                prior.append(f"{subject} != {self.operand(pat)}")
            cond = " && ".join(prior) or "true"
            if op.default is not None:
                mv, jump = self.step(beh, i, op.default)
            else:
                mv, jump = (self.move(beh, i, None) + self.inside(beh, i, None)
                            + self.forget(beh, None), self.fin(beh))
            arms += f":: atomic {{ ({cond}){self.free(' && ', mv)} -> {mv}{self.tk}skip }}; {jump} "
            self.emit(f"{lab}: if {arms}fi;")
        elif isinstance(op, Select):
            self.select(beh, i, op)
        elif isinstance(op, Call):
            self.call(beh, i, op)
        elif isinstance(op, End):
            self.emit(f"{lab}: atomic {{ {self.move(beh, i, None)}{self.inside(beh, i, None)}"
                      f"{self.forget(beh, None)}{self.tk}skip }}; {self.fin(beh)};")

    def bcast(self, beh: str, i: int, op: Bcast) -> None:
        """A broadcast, in one atomic step: every listener of each vehicle it
        reaches (every other live vehicle; under loss any subset of them)
        comes to owe a delivery (``bc_elig``), ``bc_pend`` counts them and
        the message waits in the buffer ``bc_n``/``bc_k``/``bc_v``/``bc_from``.
        While ``bc_pend > 0`` every step that does not commute with the
        deliveries waits (:meth:`free`: broadcasts, synchronisations, crashes,
        ticks, lost offers, a step into a committed state) and the listeners
        that owe one take nothing else; so the broadcast and its deliveries
        are one step as in picc, and a listener that goes on to another ``r``
        is ready for the next
        broadcast."""
        vals = [self.operand(a) for a in op.args]
        printed = self.print_event("bcast", self.pad(vals).split(", "))
        mv, jump = self.step(beh, i, op.next)
        if not self.bc:
            self.emit(f"S{i}: started; atomic {{ {printed}{mv}{self.tk}skip }}; {jump};")
            return
        reach = ""
        for d in range(1, self.nv + 1):
            live = f" && crashed[{d}] == 0" if self.crash else ""
            miss = f"; if :: skip :: bc_dl[{d}] = 0 fi" if "loss" in self.faults else ""
            reach += f"if :: me != {d}{live} -> bc_dl[{d}] = 1{miss} :: else fi; "
        mark = ("bc_p = 0; do :: bc_p < _nr_pr -> if :: bc_reg[bc_p] != 0 && bc_dl[bc_reg[bc_p]] "
                "-> bc_elig[bc_p] = 1; bc_pend++ :: else fi; bc_p++ :: else -> break od; bc_p = 0; "
                + "".join(f"bc_dl[{d}] = 0; " for d in range(1, self.nv + 1)))
        kinds = [self.kind_of(v) for v in vals]
        buf = (f"bc_n = {len(vals)}; "
               + "".join(f"bc_k[{k}] = {kd}; bc_v[{k}] = {v}; "
                         for k, (kd, v) in enumerate(zip(kinds, vals)))
               + "bc_from = me; ")
        self.emit(f"S{i}: started; atomic {{ bc_pend == 0 -> {reach}{mark}"
                  f"if :: bc_pend > 0 -> {buf}:: else fi; {printed}{mv}{self.tk}skip }}; "
                  f"{jump};")

    def select(self, beh: str, i: int, op: Select) -> None:
        """A choice: each input branch's receive is the guard of its option, so
        the choice is made by the partner that comes first; a timeout branch
        may be taken whenever the choice is current (untimed); an output
        branch's send is the guard of its option.  Beside an output branch, a
        timeout, tau or match branch may also commit while a ready receiver
        takes the withdrawn offer (the race the runtime accepts).  Broadcast
        input branches are one option, the take of a broadcast the choice's
        process owes (:meth:`bcast`): the first of them the message fits
        commits; while it owes one, no other option is open (a guard, and
        the messages' guard field), so the broadcast commits the choice in
        the step that delivers it, as in picc."""
        bt = self.m.behaviors[beh]
        setup = ""
        arms = ""
        # the other options wait while the process owes a broadcast delivery
        owes = " && bc_elig[_pid] == 0" if self.listens(beh, i) else ""
        out: tuple[str, list[str]] | None = None
        # the channel variables the choice sets up, cleared by the option taken
        kinds = [type(bt.states[b].op) for b in op.branches]
        clear = ("co = dead; " if Send in kinds else "") + "".join(
            f"cs{k} = dead; " for k, kd in enumerate(kinds) if kd is Recv)
        for b in op.branches:
            bop = bt.states[b].op
            if isinstance(bop, Send):
                c = f"f{bop.chan}"
                setup += f"if :: {c} >= 100 -> co = {c} - 100 :: else -> co = dead fi; "
                out = (c, [self.operand(x) for x in bop.args])
        for k, b in enumerate(op.branches):
            bop = bt.states[b].op
            if isinstance(bop, Recv):
                c = f"f{bop.chan}"
                setup += f"if :: {c} >= 100 -> cs{k} = {c} - 100 :: else -> cs{k} = dead fi; "
                mv, jump = self.step(beh, i, bop.next)
                arms += (f":: atomic {{ cs{k} ? {self.fields(beh, b)} -> "
                         f"{self.binds_into(bop.binds)}{self.adjust()}{self.peers(f'cs{k}')}"
                         f"{self.print_sync(c)}{mv}{self.scratch()}{clear}}}; {jump} ")
            elif isinstance(bop, SigIn):
                sk = f"me * NSIG + {self.signals.index(bop.name)}"
                mv, jump = self.step(beh, i, bop.next)
                arms += (f":: atomic {{ latch[{sk}] == 1{owes}{self.free(' && ', mv)} -> "
                         f"latch[{sk}] = 0; {mv}{clear}{self.tk}}}; {jump} ")
            elif isinstance(bop, (Tau, Match, After)):
                dst = bop.next if isinstance(bop, After) else b
                mv, jump = self.step(beh, i, dst)
                arms += (f":: atomic {{ true{owes}{self.free(' && ', mv)} -> {mv}{clear}{self.tk}}}; "
                         f"{jump} ")
                if out is not None:
                    arms += "".join(f":: {o}; {jump} " for o in self.offers(
                        "co", out[1], self.send_delta(beh, i, dst), self.send_listen(beh, i, dst)))
            elif isinstance(bop, Send):
                _, jump = self.step(beh, i, bop.next)
                arms += "".join(f":: {o}; {jump} " for o in self.offers(
                    "co", out[1] if out else [], self.send_delta(beh, i, bop.next),
                    self.send_listen(beh, i, bop.next)))
            elif isinstance(bop, BRecv):
                continue
            else:
                st = bt.states[i]
                raise ExportError(f"{beh}.{st.name} (line {st.line}): a choice branch on "
                                  f"{type(bop).__name__} is not exported to Promela")
        listen = [b for b in op.branches if isinstance(bt.states[b].op, BRecv)]
        if listen and self.bc:
            def arm(b: int) -> str:
                bop = bt.states[b].op
                assert isinstance(bop, BRecv)
                mv, jump = self.step(beh, i, bop.next)
                return self.delivered(self.binds_into(bop.binds), mv + clear, jump)
            arms += ":: " + self.take(self.first_fit(beh, listen, arm,
                                                     f"{self.took()}goto S{i}")) + " "
        if not arms:
            arms = ":: (false) "        # only broadcast inputs, and nobody broadcasts
        # a choice is no start-up step: picc's start-up takes only steps that
        # are the thread's one way on
        end = f"end_S{i}: " if self.m.info[beh].awaits_never[i] else ""
        self.emit(f"S{i}: started; {setup}{end}if {arms}fi;")

    def new_frame(self, tbeh: str, tdef: str, args: list[str]) -> list[str]:
        d = self.m.behaviors[tbeh].definitions[tdef]
        return (args + ["0"] * len(d.slots))[: len(d.slots)]

    def call(self, beh: str, i: int, op: Call) -> None:
        tbeh, tdef = op.target
        args = [self.operand(a) for a in op.args]
        frame = self.new_frame(tbeh, tdef, args)
        entry = self.m.behaviors[tbeh].definitions[tdef].entry
        st = self.m.behaviors[beh].states[i]
        if tbeh == beh:
            tmp = "".join(f"t{k} = {v}; " for k, v in enumerate(frame))
            assign = "".join(f"f{k} = t{k}; " for k in range(len(frame)))
            clear = "".join(f"f{k} = 0; " for k in range(len(frame), self.nslots[beh]))
            clear += "".join(f"t{k} = 0; " for k in range(len(frame)))
            self.local(f"S{i}", beh, i, entry, tmp + assign + clear)
            return
        change = ""
        if tdef == tbeh:
            new_auto = self.t.roles.get(tbeh)
            change = f"role[me] = {self.roles[tbeh]}; " + self.print_event(
                "role", [str(self.roles[tbeh])])
            if new_auto is not None:
                ids = [n for (a, _), n in self.modes.items() if a == new_auto]
                same = " || ".join(f"mode[me] == {n}" for n in ids) or "false"
                change += (f"if :: ({same}) -> skip :: else -> {self.auto_start(new_auto, True)}"
                           f"latch_clear(me) fi; ")
        target, _ = self.dest(tbeh, entry)
        run = "" if target is None else (
            self.move(tbeh, None, entry)
            + self.spawn(tbeh, entry, self.frame_args(tbeh, frame)))
        run += self.inside(beh, i, None) + self.inside(tbeh, None, entry)
        code = f"{self.move(beh, i, None)}{change}{run}"
        self.emit(f"S{i}: atomic {{ {self.gate(code)}{code}{self.tk}skip }}; "
                  f"{self.fin(beh)}; "
                  f"/* {st.name} */")

    def inline_sites(self, beh: str) -> list[tuple[int, int]]:
        """The timed replications of ``beh`` whose copies run in the
        replication's own process: (site, state)."""
        return [(r, i) for (b, i), r in sorted(self.site.items())
                if b == beh and self.bodies[r][0] == beh]

    def fin(self, beh: str) -> str:
        """Where a process goes when its thread ends: a copy of a timed
        replication run inline goes back to the replication (``FIN``)."""
        return "goto FIN" if self.inline_sites(beh) else "goto END"

    def replicate(self, beh: str, i: int, op: Replicate) -> None:
        if op.target is None:
            gbeh, gframe = beh, [f"f{k}" for k in range(self.nslots[beh])]
        else:
            gbeh, gdef = op.target
            gframe = self.new_frame(gbeh, gdef, [self.operand(a) for a in op.args])
        gop = self.m.behaviors[gbeh].states[op.guard].op
        frame = (gframe + ["0"] * self.nslots[gbeh])[: self.nslots[gbeh]]
        setup = "".join(f"g{k} = {v}; " for k, v in enumerate(frame))
        if isinstance(gop, Recv):
            wait = (f"cc ? {self.fields(gbeh, op.guard)}; " + self.binds_into(gop.binds, "g")
                    + self.adjust() + self.peers("cc"))
            wait += self.print_sync(f"g{gop.chan}") + self.scratch()
            pre = f"cc = g{gop.chan} - 100; "
        elif isinstance(gop, BRecv):
            # always ready: the process takes each broadcast it owes, and a
            # copy starts for each that fits
            self.emit(f"S{i}: atomic {{ {setup}skip }};")
            if not self.bc:
                self.emit(f"end_R{i}: (false);")
                return
            nxt = gop.next
            target, _ = self.dest(gbeh, nxt)
            spawn = self.inside(gbeh, None, nxt) + ("" if target is None else (
                self.move(gbeh, None, nxt) + self.spawn(
                    gbeh, nxt, ", ".join(f"g{k}" for k in range(self.nslots[gbeh])))))
            arm = self.delivered(self.binds_into(gop.binds, "g"), spawn + setup, f"goto end_R{i}")
            self.emit(f"end_R{i}: " + self.take(self.first_fit(
                gbeh, [op.guard], lambda _: arm, f"{self.took()}goto end_R{i}")) + ";")
            return
        elif isinstance(gop, SigIn):
            k = f"me * NSIG + {self.signals.index(gop.name)}"
            wait = f"latch[{k}] == 1{self.free(' && ')} -> latch[{k}] = 0; {self.tk}"
            pre = ""
        elif isinstance(gop, After):
            # a copy starts whenever no thread of the vehicle is inside its body
            r = self.site[(beh, i)]
            wait = f"started && inb{r}[me] == 0{self.free(' && ')} -> {self.tk}"
            pre = ""
            if gbeh == beh:
                # the copy runs in this process, which comes back here when the
                # copy's thread ends: a process per copy would stay in SPIN's
                # state once a later one was started (SPIN frees processes only
                # in the reverse order of their creation)
                nxt = gop.next
                target, jump = self.dest(gbeh, nxt)
                start = "".join(f"f{k} = g{k}; " for k in range(self.nslots[beh]))
                self.emit(f"S{i}: atomic {{ {setup}skip }};")
                self.emit(f"end_R{i}: atomic {{ {wait}{self.inside(gbeh, None, nxt)}"
                          f"{self.move(gbeh, None, target)}{self.listen_move(gbeh, None, target)}"
                          f"{start}rep = {r + 1} }}; {jump};")
                return
        else:
            raise ExportError(f"replication guarded by {type(gop).__name__} is not exported")
        nxt = gop.next
        target, _ = self.dest(gbeh, nxt)
        spawn = self.inside(gbeh, None, nxt) + ("" if target is None else (
            self.move(gbeh, None, nxt) + self.spawn(
                gbeh, nxt, ", ".join(f"g{k}" for k in range(self.nslots[gbeh])))))
        self.emit(f"S{i}: atomic {{ {setup}{pre}skip }};")
        self.emit(f"end_R{i}: atomic {{ {wait}{spawn}{setup}skip }}; goto end_R{i};")

    # ------------------------------------------------------------ whole model
    def behavior(self, beh: str) -> None:
        bt = self.m.behaviors[beh]
        n = self.nslots[beh]
        params = "; ".join(f"short f{k}" for k in range(n))
        self.emit(f"proctype B_{_ident(beh)}(int me; int st; {params}) {{")
        nsel = max([0] + [len(st.op.branches) for st in bt.states if isinstance(st.op, Select)])
        names = (["cc", "k", "ra", "rd"] + [f"m{k}" for k in range(self.arity)]
                 + [f"t{k}" for k in range(n)] + [f"g{k}" for k in range(max(self.nslots.values()))]
                 + [f"cs{k}" for k in range(nsel)] + ["co"] + [f"mk{k}" for k in range(self.arity)]
                 + ["mn"] + (["rep"] if self.inline_sites(beh) else []) + (["rg"] if self.bc else []))
        chans = {"cc", "co"} | {f"cs{k}" for k in range(nsel)}
        # values fit a short (at most 100 + 255): a smaller state vector for pan
        self.emit("  " + " ".join(f"{'chan' if x in chans else 'short'} {x};" for x in names))
        self.emit(f"  {self.body_open()}if")
        for i in range(len(bt.states)):
            self.emit(f"  :: st == {i} -> goto S{i}")
        self.emit("  fi;")
        for i in range(len(bt.states)):
            self.state(beh, i)
        inline = self.inline_sites(beh)
        if inline:
            back = " ".join(f":: rep == {r + 1} -> rep = 0; goto end_R{i}" for r, i in inline)
            self.emit(f"FIN: if {back} :: else -> skip fi;")
        clear = ["st"] + [f"f{k}" for k in range(n)] + [x for x in names if x not in chans]
        self.emit(f"END: skip{self.body_close(clear, sorted(chans))}")
        self.emit("}")
        self.emit()

    def body_open(self) -> str:
        return "{ " if self.crash else ""

    def body_close(self, local: tuple[str, ...] | list[str] = (),
                   chans: tuple[str, ...] | list[str] = ()) -> str:
        """With crash, a process of vehicle ``me`` is a block left by its
        escape once the vehicle has crashed: SPIN gives the escape priority
        over every other statement of the block, and a process that has left
        it has ended (a valid end state).  The escape clears the process's
        variables: an ended process stays in SPIN's state until the processes
        started after it end too, and what it held no longer matters."""
        if not self.crash:
            return ""
        clear = "".join(f"{x} = 0; " for x in local) + "".join(f"{x} = dead; " for x in chans)
        if self.bc:
            clear += "bc_reg[_pid] = 0; bc_elig[_pid] = 0; "
        return f" }} unless {{ atomic {{ crashed[me] -> {clear}skip }} }}"

    def crash_process(self) -> None:
        """With crash: ``Crash`` stops any set of live vehicles in one step,
        but only after some step of the model (``moved``): a crash is no way
        on, so in a state where nothing else can move the model is stuck —
        SPIN's invalid end state or ``timeout`` — as picc counts it terminal.
        A crash that the step before it could not have enabled loses nothing:
        crashing removes threads and never enables a step, so crashes are
        gathered into one step between two steps of the model."""
        e = self.emit
        # what nobody reads after the crash is cleared (fewer states for SPIN)
        arms = "".join(
            f"if :: crashed[{v}] == 0 -> crashed[{v}] = 1; nout[{v}] = 0; nserv[{v}] = 0; "
            f"committed[{v}] = 0; mode[{v}] = 0; latch_clear({v}); "
            + "".join(f"inb{r}[{v}] = 0; " for r in range(len(self.bodies))) +
            f"printf(\"@E crash {v}\\n\") :: skip fi; "
            for v in range(1, self.nv + 1))
        e("proctype Crash() {")
        e(f"end_c: do :: atomic {{ started && moved{self.free(' && ')} -> moved = 0; {arms}}} od")
        e("}")
        e()

    def render(self) -> str:
        nv = self.nv
        e = self.emit
        e(f"/* Promela export of {self.t.spec_path} for the instance "
          f"{self.inst.describe()}, by picc export --promela. */")
        for a in self.inst.assumptions():
            e(f"/* assumed: {a} */")
        e(f"#define NV {nv}")
        e(f"#define NSIG {max(1, len(self.signals))}")
        # each vehicle takes its fresh names from a pool of its own: which
        # vehicle made a name first is no longer part of the state (picc's
        # canonical form renames names by first use)
        per = max(1, self.pool // nv)
        e(f"#define NPER {per}  /* fresh names per vehicle */")
        e(f"#define NPOOL {per * nv}")
        e("#define KIND(v) ((v) == 0 -> 0 : ((v) <= 2 -> 1 : ((v) < 100 -> 2 : 3)))")
        fields = ", ".join(["int"] * self.nfields())
        e(f"chan pool[NPOOL] = [0] of {{ {fields} }};")
        e(f"chan dead = [0] of {{ {fields} }};     /* an input on a value that is no channel */")
        e("int nfresh[NV + 1]; bit started = 0;  /* per vehicle: fresh names taken */")
        e("int nout[NV + 1]; int nserv[NV + 1];  /* per vehicle: threads at an output, "
          "unanswered service requests */")
        e(f"byte chk = {CHECK_EXCLUSIVE | CHECK_ORPHAN};  /* which assertions are checked "
          "(environment variable PICC_CHECK) */")
        e("int role[NV + 1]; int mode[NV + 1]; int ldr[NV + 1]; int joinpick[NV + 1];")
        e("int committed[NV + 1];")
        if self.bc:
            e("/* broadcast delivery: per process, the vehicle it listens for (0: none) and")
            e("   whether it owes the pending broadcast a take; the copies owed; the")
            e("   message; scratch (always 0 between steps) */")
            e("byte bc_reg[255]; bit bc_elig[255]; int bc_pend = 0;")
            e(f"int bc_n = 0; int bc_k[{self.arity}]; int bc_v[{self.arity}]; int bc_from = 0;")
            e("byte bc_p = 0; bit bc_dl[NV + 1];")
        e("bit latch[(NV + 1) * NSIG];")
        for r, (gbeh, _) in enumerate(self.bodies):
            e(f"int inb{r}[NV + 1];  /* threads inside timed replication {r}'s body ({gbeh}) */")
        if self.crash:
            e("bit crashed[NV + 1]; bit moved = 1;  /* crashed vehicles; a step since the last "
              "crash */")
        if self.peer_tables:
            # SPIN numbers channels from 1: the pool, then ``dead``
            e("#define NCH (NPOOL + 2)")
            e("byte peer[(NV + 1) * NCH];  /* peer tables: channel -> vehicle */")
        for var in self.vars:
            e(f"int {self.var(var)}[NV + 1];")
        e("inline latch_clear(v) { " + " ".join(
            f"latch[v * NSIG + {k}] = 0;" for k in range(max(1, len(self.signals)))) + " }")
        e()
        for beh in sorted(self.m.behaviors):
            self.behavior(beh)
        # the environment: guarded transitions, service answers
        e("proctype Auto(int me) {")
        arms = ""
        for (auto, mode), num in self.modes.items():
            for tr in self.t.automata[auto].modes[mode].transitions:
                if tr.signal is None and not self.inst.never.intersection(tr.emits):
                    arms += (f"  :: atomic {{ started && mode[me] == {num} -> "
                             f"{self.fire(auto, mode, tr)}{self.tk}}}\n")
        if arms:
            e(f"  {self.body_open()}skip;")
            e("end: do")
            e(arms.rstrip("\n"))
            e(f"  od{self.body_close()}")
        else:
            e("  skip")
        e("}")
        e()
        e("proctype Svc_join(int me; int reply; int arg) {")
        e("  chan c;")
        picks = " ".join(f":: (role[{d}] == {self.roles.get('Follower', -1)} && me != {d}) -> "
                         f"joinpick[me] = {d}" for d in range(1, nv + 1))
        other = " ".join(f":: (role[{d}] != {self.roles.get('Leader', -1)} && me != {d}) -> "
                         f"joinpick[me] = {d}" for d in range(1, nv + 1))
        e(f"  {self.body_open()}atomic {{ if :: joinpick[me] == 0 -> if {picks} :: else -> if {other} :: else -> skip fi fi "
          ":: else -> skip fi };")
        e("  c = reply - 100;")
        e(f"end_s: if :: arg == 10 + joinpick[me] -> c ! {self.answer('2')} "
          f":: else -> c ! {self.answer('1')} fi;")
        e(f"  nserv[me]--{self.body_close()}")
        e("}")
        e()
        e("proctype Svc_any(int me; int reply; int arg) {")
        e("  chan c;")
        e(f"  {self.body_open()}c = reply - 100;")
        e(f"end_s: if :: c ! {self.answer('1')} :: c ! {self.answer('2')} fi;")
        e(f"  nserv[me]--{self.body_close()}")
        e("}")
        e()
        e("/* In a state where nothing can move (SPIN's timeout), no output and no")
        e("   service request may be left waiting (no_orphan_message). */")
        e("proctype Watch() {")
        e("  started;")
        waiting = " + ".join(f"nout[{v}] + nserv[{v}]" for v in range(1, nv + 1))
        e(f"end_w: timeout -> assert(!(chk & {CHECK_ORPHAN}) || {waiting} == 0)")
        e("}")
        e()
        if self.crash:
            self.crash_process()
        e("init {")
        e('  c_code { if (getenv("PICC_CHECK")) now.chk = atoi(getenv("PICC_CHECK")); };')
        e("  atomic {")
        e("    run Watch();")
        if self.crash:
            e("    run Crash();")
        for v in self.inst.vehicles:
            bt = self.m.behaviors[v.role]
            e(f"    role[{v.addr}] = {self.roles[v.role]};")
            if v.leader is not None:
                e(f"    ldr[{v.addr}] = {10 + v.leader};")
            if v.join is not None:
                e(f"    joinpick[{v.addr}] = {v.join};")
            start = self.t.roles.get(v.role)
            e("    " + self.auto_start(start, False).replace("[me]", f"[{v.addr}]"))
            e(f"    run Auto({v.addr});")
            entry = bt.entry.entry
            counts = self.inside(v.role, None, entry).replace("[me]", f"[{v.addr}]")
            if counts:
                e(f"    {counts}")
            if not self.frozen(v.role, entry):
                e("    " + self.spawn(v.role, entry, self.frame_args(v.role, []), str(v.addr)))
        e("  }")
        e("  timeout -> started = 1")
        e("}")
        return "\n".join(self.out) + "\n"


def signal_names(table: ProgramTable) -> list[str]:
    """Every signal name of the spec, in the order the export's ``@E sigout``
    lines number them."""
    return sorted({s for at in table.automata.values() for s in at.outputs}
                  | {s for bt in table.behaviors.values() for s in bt.signals_in}
                  | {st.op.name for bt in table.behaviors.values() for st in bt.states
                     if isinstance(st.op, SigOut)})


def default_pool(table: ProgramTable, instance: Instance) -> int:
    """Enough fresh names for the instance: each vehicle has a pool of its own
    (:meth:`_Exporter.render`), in which each ``(new ...)`` site may run once
    per vehicle it meets (a session per pair); at most 200 in all."""
    sites = sum(len(st.op.slots) for bt in table.behaviors.values() for st in bt.states
                if isinstance(st.op, Fresh))
    n = len(instance.vehicles)
    return n * max(4, min(sites * n + 1, 200 // n))


def export_promela(table: ProgramTable, instance: Instance, *, services: str = "rule",
                   pool: int | None = None, faults: frozenset[str] = frozenset()) -> str:
    """The Promela model of ``table`` over ``instance`` (see the module doc);
    ``faults`` may hold ``loss`` and ``crash``."""
    if pool is None:
        pool = default_pool(table, instance)
    return _Exporter(table, instance, services, pool, faults).render()


PAN_FLAGS = ("-DSAFETY", "-DCOLLAPSE", "-DVECTORSZ=16384", "-DMEMLIM=2048")
