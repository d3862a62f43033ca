"""Export an instance to Promela, so that SPIN checks it independently.

The model follows the verifier's semantics (``picc/verify/step.py``):

* **values** are ``int``: 0 none, 1 False, 2 True, ``10 + a`` vehicle ``a``,
  ``100 + c`` the channel whose SPIN channel number is ``c``.  Channels travel
  inside messages of other channels: Promela's channels of channels carry
  the π-calculus's mobility.  ``(new x)`` takes the next channel of a global
  pool of rendezvous channels (``NPOOL`` of them; running out is an
  assertion failure that says so).
* **threads** are processes: one proctype per behavior whose labels are the
  behavior's states; a call within the behavior is a ``goto`` with a new
  frame, ``||`` and replication ``run`` new processes, a call into another
  behavior's entry changes ``role[me]`` (and the automaton) and runs it.
  Point-to-point communication is rendezvous on the channel (every channel of
  the corpus is known to two vehicles at most, where this agrees with routing
  by peer table).
* **broadcast** is one atomic step that puts a copy into the inbox of every
  other vehicle for each of its threads ready on ``r`` (replicated listeners
  are always ready); nobody ready, the message is lost.
* **automata** keep their discrete skeleton: ``mode[v]``, leader variables,
  latched output signals; a signal fires its transition at once, a guarded
  transition fires at any time (a process per vehicle), ``become`` switches.
* **environment**: commands are ``skip`` (``set_ldr`` writes ``ldr[v]``),
  ``get_id``/``get_ldr`` read the state, ``join_ok`` is answered by a process
  following the join rule.
* **start-up**: no communication before every vehicle has done its local
  start-up steps (``timeout`` in ``init``), as in the verifier.
* **properties**: *invalid end state* is a deadlock (replicated listeners,
  server loops and the automaton processes carry ``end`` labels; inert
  threads such as ``Leader = 'drive . Leader`` are left out, as the verifier
  freezes them); ``assert`` fails on a dropped signal (an orphan message) and
  on a vehicle with two committed threads (exclusive cooperation).
"""

from __future__ import annotations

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
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.step import JOIN_SERVICES


class ExportError(ValueError):
    """The spec uses something the Promela export does not carry over; says what."""


def _ident(s: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in s)


class _Exporter:
    def __init__(self, table: ProgramTable, inst: Instance, services: str, pool: int) -> None:
        self.t = table
        self.m = Model(table)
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

    def move(self, beh: str, src: int | None, dst: int | None) -> str:
        """Bookkeeping of committed threads when a thread goes from src to dst."""
        a = src is not None and self.committed(beh, src)
        b = dst is not None and self.committed(beh, dst)
        if a and not b:
            return "committed[me]--; "
        if b and not a:
            return "committed[me]++; assert(committed[me] <= 1); "
        return ""

    def pad(self, vals: list[str]) -> str:
        return ", ".join((vals + ["0"] * self.arity)[: self.arity])

    def binds(self, binds: tuple[int, ...]) -> str:
        names = [f"f{b}" for b in binds]
        return ", ".join((names + ["_"] * self.arity)[: self.arity])

    def goto(self, beh: str, src: int, dst: int) -> str:
        """Continue at ``dst``; an inert state ends the process (it only loops)."""
        if self.m.info[beh].inert[dst] and not isinstance(self.m.behaviors[beh].states[dst].op, End):
            return self.move(beh, src, None) + "goto END"
        return self.move(beh, src, dst) + f"goto S{dst}"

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

    # ------------------------------------------------------------ states
    def state(self, beh: str, i: int) -> None:
        bt = self.m.behaviors[beh]
        st = bt.states[i]
        op = st.op
        lab = f"S{i}"
        self.emit(f"  /* {st.name}, line {st.line} */")
        if isinstance(op, Send):
            c = f"f{op.chan}"
            vals = [self.operand(a) for a in op.args]
            self.emit(f"{lab}: started; ({c} >= 100); cc = {c} - 100; cc ! {self.pad(vals)}; "
                      f"{self.goto(beh, i, op.next)};")
        elif isinstance(op, Recv):
            c = f"f{op.chan}"
            end = f"end_S{i}: " if self.m.info[beh].server[i] else ""
            self.emit(f"{lab}: ({c} >= 100); cc = {c} - 100; {end}cc ? {self.binds(op.binds)}; "
                      f"{self.goto(beh, i, op.next)};")
        elif isinstance(op, BRecv):
            self.emit(f"{lab}: bready[me]++; bq[me] ? {self.binds(op.binds)}; "
                      f"{self.goto(beh, i, op.next)};")
        elif isinstance(op, Bcast):
            msg = self.pad([self.operand(a) for a in op.args])
            body = ""
            for d in range(1, self.nv + 1):
                body += (f"if :: me != {d} -> k = brepl[{d}] + bready[{d}]; bready[{d}] = 0; "
                         f"do :: k > 0 -> bq[{d}] ! {msg}; k-- :: else -> break od "
                         f":: else -> skip fi; ")
            self.emit(f"{lab}: started; atomic {{ {body}}}; {self.goto(beh, i, op.next)};")
        elif isinstance(op, Command):
            code = "skip"
            if op.name == "set_ldr" and op.args:
                code = f"ldr[me] = {self.operand(op.args[0])}"
            self.emit(f"{lab}: {code}; {self.goto(beh, i, op.next)};")
        elif isinstance(op, Query):
            if op.name == "get_id":
                code = "; ".join(f"f{b} = 10 + me" for b in op.binds) or "skip"
            elif op.name == "get_ldr":
                code = "; ".join(f"f{b} = ldr[me]" for b in op.binds) or "skip"
            else:
                code = "; ".join(
                    "if " + " ".join(f":: f{b} = {10 + v}" for v in range(1, self.nv + 1)) + " fi"
                    for b in op.binds) or "skip"
            self.emit(f"{lab}: {code}; {self.goto(beh, i, op.next)};")
        elif isinstance(op, Service):
            arg = self.operand(op.args[0]) if op.args else "0"
            kind = "Svc_join" if op.name in JOIN_SERVICES and self.services == "rule" else "Svc_any"
            self.emit(f"{lab}: started; run {kind}(me, {self.operand(op.reply)}, {arg}); "
                      f"{self.goto(beh, i, op.next)};")
        elif isinstance(op, SigOut):
            arms = ""
            for (auto, mode), num in self.modes.items():
                trs = [tr for tr in self.t.automata[auto].modes[mode].transitions
                       if tr.signal == op.name]
                if not trs:
                    continue
                fires = " ".join(f":: {self.fire(auto, mode, tr)}" for tr in trs)
                guarded = all(tr.guard is not None or tr.guard_text for tr in trs)
                if guarded:
                    fires += " :: assert(0) /* dropped: every guard false */"
                arms += f":: mode[me] == {num} -> if {fires} fi "
            arms += ":: else -> assert(0) /* signal dropped: no transition for it */ "
            self.emit(f"{lab}: started; atomic {{ if {arms}fi }}; {self.goto(beh, i, op.next)};")
        elif isinstance(op, SigIn):
            k = f"me * NSIG + {self.signals.index(op.name)}"
            self.emit(f"{lab}: started; atomic {{ latch[{k}] == 1 -> latch[{k}] = 0 }}; "
                      f"{self.goto(beh, i, op.next)};")
        elif isinstance(op, Tau):
            self.emit(f"{lab}: skip; {self.goto(beh, i, op.next)};")
        elif isinstance(op, Fresh):
            code = " ".join(f"assert(nfresh < NPOOL /* pool of fresh names exhausted */); "
                            f"cc = pool[nfresh]; f{s} = cc; f{s} = f{s} + 100; nfresh++;" for s in op.slots)
            self.emit(f"{lab}: atomic {{ {code} }}; {self.goto(beh, i, op.next)};")
        elif isinstance(op, Fork):
            runs = ""
            for b in op.branches[1:]:
                if self.m.info[beh].inert[b] and not isinstance(bt.states[b].op, End):
                    continue
                frame = [f"f{k}" for k in range(self.nslots[beh])]
                runs += (self.move(beh, None, b)
                         + f"run B_{_ident(beh)}(me, {b}, {self.frame_args(beh, frame)}); ")
            self.emit(f"{lab}: atomic {{ {runs}skip }}; {self.goto(beh, i, op.branches[0])};")
        elif isinstance(op, Replicate):
            self.replicate(beh, i, op)
        elif isinstance(op, Match):
            arms = ""
            prior: list[str] = []
            for pat, tgt in op.arms:
                cond = " && ".join(prior + [f"{self.operand(op.subject)} == {self.operand(pat)}"])
                arms += f":: ({cond}) -> {self.goto(beh, i, tgt)} "
                prior.append(f"{self.operand(op.subject)} != {self.operand(pat)}")
            other = (self.goto(beh, i, op.default) if op.default is not None
                     else self.move(beh, i, None) + "goto END")
            arms += f":: else -> {other} "
            self.emit(f"{lab}: if {arms}fi;")
        elif isinstance(op, Select):
            arms = ""
            for b in op.branches:
                bop = bt.states[b].op
                if isinstance(bop, Recv):
                    c = f"f{bop.chan}"
                    arms += (f":: ({c} >= 100) -> cc = {c} - 100; cc ? {self.binds(bop.binds)}; "
                             f"{self.goto(beh, i, bop.next)} ")
                elif isinstance(bop, (Tau, Match)):
                    arms += f":: skip -> goto S{b} "
                else:
                    raise ExportError(f"{beh}.{st.name} (line {st.line}): a choice branch on "
                                      f"{type(bop).__name__} is not exported to Promela")
            self.emit(f"{lab}: if {arms}fi;")
        elif isinstance(op, Call):
            self.call(beh, i, op)
        elif isinstance(op, End):
            self.emit(f"{lab}: {self.move(beh, i, None)}goto END;")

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
            tmp = "; ".join(f"t{k} = {v}" for k, v in enumerate(frame)) or "skip"
            assign = "; ".join(f"f{k} = t{k}" for k in range(len(frame))) or "skip"
            clear = "; ".join(f"f{k} = 0" for k in range(len(frame), self.nslots[beh]))
            self.emit(f"S{i}: atomic {{ {tmp}; {assign}; {clear + ';' if clear else ''} "
                      f"}}; {self.goto(beh, i, entry)};")
            return
        change = ""
        if tdef == tbeh:
            new_auto = self.t.roles.get(tbeh)
            change = f"role[me] = {self.roles[tbeh]}; "
            if new_auto is not None:
                ids = [n for (a, _), n in self.modes.items() if a == new_auto]
                same = " || ".join(f"mode[me] == {n}" for n in ids) or "false"
                change += (f"if :: ({same}) -> skip :: else -> {self.auto_start(new_auto, True)}"
                           f"latch_clear(me) fi; ")
        inert = self.m.info[tbeh].inert[entry]
        run = "" if inert else f"run B_{_ident(tbeh)}(me, {entry}, {self.frame_args(tbeh, frame)}); "
        self.emit(f"S{i}: atomic {{ {self.move(beh, i, None)}{change}{run}}}; goto END; "
                  f"/* {st.name} */")

    def replicate(self, beh: str, i: int, op: Replicate) -> None:
        if op.target is None:
            gbeh, gframe = beh, [f"f{k}" for k in range(self.nslots[beh])]
        else:
            gbeh, gdef = op.target
            gframe = self.new_frame(gbeh, gdef, [self.operand(a) for a in op.args])
        gop = self.m.behaviors[gbeh].states[op.guard].op
        frame = (gframe + ["0"] * self.nslots[gbeh])[: self.nslots[gbeh]]
        setup = "; ".join(f"g{k} = {v}" for k, v in enumerate(frame))
        if isinstance(gop, (Recv, BRecv)):
            binds = dict(enumerate(gop.binds))
            recv = ", ".join(
                [f"g{binds[k]}" if k in binds else "_" for k in range(self.arity)])
        if isinstance(gop, Recv):
            wait = f"cc ? {recv}"
            pre = f"cc = g{gop.chan} - 100; "
        elif isinstance(gop, BRecv):
            wait = f"bq[me] ? {recv}"
            pre = "brepl[me]++; "
        elif isinstance(gop, SigIn):
            k = f"me * NSIG + {self.signals.index(gop.name)}"
            wait = f"latch[{k}] == 1 -> latch[{k}] = 0"
            pre = ""
        else:
            raise ExportError(f"replication guarded by {type(gop).__name__} is not exported")
        nxt = gop.next
        spawn = (self.move(gbeh, None, nxt)
                 + f"run B_{_ident(gbeh)}(me, {nxt}, "
                 + ", ".join(f"g{k}" for k in range(self.nslots[gbeh])) + ")")
        self.emit(f"S{i}: atomic {{ {setup}; {pre}}};")
        self.emit(f"end_R{i}: atomic {{ {wait}; {spawn}; "
                  + "; ".join(f"g{k} = {v}" for k, v in enumerate(frame))
                  + f" }}; goto end_R{i};")

    # ------------------------------------------------------------ whole model
    def behavior(self, beh: str) -> None:
        bt = self.m.behaviors[beh]
        n = self.nslots[beh]
        params = "; ".join(f"int f{k}" for k in range(n))
        self.emit(f"proctype B_{_ident(beh)}(int me; int st; {params}) {{")
        self.emit("  chan cc; int k; " + " ".join(f"int t{k};" for k in range(n))
                  + " " + " ".join(f"int g{k};" for k in range(max(self.nslots.values()))))
        self.emit("  if")
        for i in range(len(bt.states)):
            self.emit(f"  :: st == {i} -> goto S{i}")
        self.emit("  fi;")
        for i in range(len(bt.states)):
            self.state(beh, i)
        self.emit("END: skip")
        self.emit("}")
        self.emit()

    def render(self) -> str:
        nv = self.nv
        e = self.emit
        e(f"/* Promela export of {self.t.spec_path} for the instance "
          f"{self.inst.describe()}, by picc export --promela. */")
        e(f"#define NV {nv}")
        e(f"#define NSIG {max(1, len(self.signals))}")
        e(f"#define NPOOL {self.pool}")
        fields = ", ".join(["int"] * self.arity)
        e(f"chan pool[NPOOL] = [0] of {{ {fields} }};")
        e(f"chan bq[NV + 1] = [{4 * nv}] of {{ {fields} }};")
        e("int nfresh = 0; bit started = 0;")
        e("int role[NV + 1]; int mode[NV + 1]; int ldr[NV + 1]; int joinpick[NV + 1];")
        e("int committed[NV + 1]; int bready[NV + 1]; int brepl[NV + 1];")
        e("bit latch[(NV + 1) * NSIG];")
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
                if tr.signal is None:
                    arms += (f"  :: atomic {{ started && mode[me] == {num} -> "
                             f"{self.fire(auto, mode, tr)}}}\n")
        if arms:
            e("end: do")
            e(arms.rstrip("\n"))
            e("  od")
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
        e(f"  atomic {{ if :: joinpick[me] == 0 -> if {picks} :: else -> if {other} fi fi "
          ":: else -> skip fi };")
        e("  c = reply - 100;")
        e(f"  if :: arg == 10 + joinpick[me] -> c ! {self.pad(['2'])} "
          f":: else -> c ! {self.pad(['1'])} fi")
        e("}")
        e()
        e("proctype Svc_any(int me; int reply; int arg) {")
        e("  chan c;")
        e(f"  c = reply - 100; if :: c ! {self.pad(['1'])} :: c ! {self.pad(['2'])} fi")
        e("}")
        e()
        e("init {")
        e("  atomic {")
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
            if not self.m.info[v.role].inert[entry]:
                e(f"    run B_{_ident(v.role)}({v.addr}, {entry}, "
                  f"{self.frame_args(v.role, [])});")
        e("  }")
        e("  timeout -> started = 1")
        e("}")
        return "\n".join(self.out) + "\n"


def default_pool(table: ProgramTable, instance: Instance) -> int:
    """Enough fresh names for the instance: each ``(new ...)`` site may run once per
    vehicle and per vehicle it meets (a session per pair), at most 200."""
    sites = sum(len(st.op.slots) for bt in table.behaviors.values() for st in bt.states
                if isinstance(st.op, Fresh))
    n = len(instance.vehicles)
    return max(4, min(200, sites * n + n))


def export_promela(table: ProgramTable, instance: Instance, *, services: str = "rule",
                   pool: int | None = None) -> str:
    """The Promela model of ``table`` over ``instance`` (see the module doc)."""
    if pool is None:
        pool = default_pool(table, instance)
    return _Exporter(table, instance, services, pool).render()


PAN_FLAGS = ("-DSAFETY", "-DCOLLAPSE", "-DVECTORSZ=16384", "-DMEMLIM=2048")
