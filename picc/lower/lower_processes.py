"""Pass: every definition of every behavior to states, a state per
continuation point.

States are numbered per behavior, definition by definition in source order,
and inside a definition in preorder (a prefix before its continuation, the
parts of ``||`` left to right).  A definition's entry state carries its name
(``Ident``), the others ``Ident.1``, ``Ident.2``... in that order.

Free names resolve by the interface kind (``collect_interface``): a command
output is :class:`Command`, a query input :class:`Query`, a service output
:class:`Service` (reply channel first), a signal :class:`SigOut` /
:class:`SigIn`; ``'b<..>`` is :class:`Bcast` and ``r(..)`` :class:`BRecv`;
anything bound is a channel :class:`Send` / :class:`Recv` on its slot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from picc.diagnostics import Span
from picc.lower.context import Frame, LowerContext, LoweringFailed, key
from picc.runtime.ir import (
    After,
    Bcast,
    BehaviorTable,
    BRecv,
    Call,
    Command,
    DefInfo,
    End,
    Fork,
    Fresh,
    Lit,
    Match,
    Op,
    Operand,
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
from picc.syntax import ast

INPUT_OPS = (Recv, BRecv, SigIn, After)      # what may guard a replication
MAX_CALL_CHAIN = 1000                 # A = B(x), B = C(x)... followed for `!A`

Env = dict[str, int]


@dataclass
class _Pending:
    """A state being built: its process, the names in scope, its successors."""

    name: str
    line: int
    proc: ast.Process
    env: Env
    definition: str
    children: list[int] = field(default_factory=list)


@dataclass
class _BehaviorBuild:
    states: list[_Pending] = field(default_factory=list)
    ops: dict[int, Op] = field(default_factory=dict)
    entries: dict[str, int] = field(default_factory=dict)
    replicate_calls: list[tuple[int, tuple[str, str], tuple[Operand, ...]]] = field(
        default_factory=list)


class _Lowerer:
    def __init__(self, ctx: LowerContext) -> None:
        self.ctx = ctx
        self.failed = False
        self.builds: dict[str, _BehaviorBuild] = {}

    def error(self, code: str, message: str, span: Span) -> None:
        self.ctx.error(code, message, span)
        self.failed = True

    # ------------------------------------------------------------ numbering
    def number(self, behavior: str, definition: ast.Definition) -> None:
        """Give every process of the definition its state index, in preorder."""
        build = self.builds.setdefault(behavior, _BehaviorBuild())
        frame = self.ctx.frames[(behavior, definition.name.text)]
        env = {p.text: frame.binders[key(p.span)] for p in definition.params}
        dname = definition.name.text
        build.entries[dname] = len(build.states)
        # (process, env, parent index or -1)
        stack: list[tuple[ast.Process, Env, int]] = [(definition.body, env, -1)]
        count = 0
        while stack:
            proc, scope, parent = stack.pop()
            index = len(build.states)
            name = dname if count == 0 else f"{dname}.{count}"
            count += 1
            line = proc.prefix.span.line if isinstance(proc, ast.Seq) else proc.span.line
            build.states.append(_Pending(name, line, proc, scope, dname))
            if parent >= 0:
                build.states[parent].children.append(index)
            for child, child_env in reversed(self.scoped_children(proc, scope, frame)):
                stack.append((child, child_env, index))

    @staticmethod
    def scoped_children(proc: ast.Process, env: Env, frame: Frame) -> list[tuple[ast.Process, Env]]:
        if isinstance(proc, ast.Seq):
            inner = dict(env)
            if isinstance(proc.prefix, ast.Input):
                for b in proc.prefix.binders:
                    inner[b.text] = frame.binders[key(b.span)]
            return [(proc.body, inner)]
        if isinstance(proc, ast.Restrict):
            inner = dict(env)
            for n in proc.names:
                inner[n.text] = frame.binders[key(n.span)]
            return [(proc.body, inner)]
        if isinstance(proc, ast.Repl):
            # `!A(args)` copies A itself: the call is no state of this definition
            return [] if isinstance(proc.body, ast.Call) else [(proc.body, env)]
        if isinstance(proc, ast.Par):
            return [(p, env) for p in proc.parts]
        if isinstance(proc, ast.Choice):
            return [(p, env) for p in proc.branches]
        if isinstance(proc, ast.Match):
            return [(a.body, env) for a in proc.arms]
        return []

    # ------------------------------------------------------------ operations
    def operand(self, value: ast.Value, env: Env) -> Operand:
        if isinstance(value, ast.Const):
            return Lit(value.value)
        slot = env.get(value.text)
        if slot is None:
            self.error("E0405", f"`{value.text}` is not bound here; only bound names and "
                       "True/False can be sent, matched or passed", value.span)
            return Lit(False)
        return slot

    def operands(self, values: tuple[ast.Value, ...], env: Env) -> tuple[Operand, ...]:
        return tuple(self.operand(v, env) for v in values)

    def binds(self, binders: tuple[ast.Ident, ...], frame: Frame) -> tuple[int, ...]:
        return tuple(frame.binders[key(b.span)] for b in binders)

    def prefix_op(self, prefix: ast.Prefix, env: Env, frame: Frame, nxt: int) -> Op:
        if isinstance(prefix, ast.Tau):
            return Tau(nxt)
        if isinstance(prefix, ast.After):
            assert prefix.seconds is not None           # E0115 in the checks
            return After(prefix.seconds, nxt)
        chan = prefix.channel
        name = chan.text
        if isinstance(prefix, ast.Output):
            if name in env:
                return Send(env[name], self.operands(prefix.objects, env), nxt)
            if name == "b":
                return Bcast(self.operands(prefix.objects, env), nxt)
            kind = self.ctx.interface.get(name)
            if kind == "command":
                return Command(name, self.operands(prefix.objects, env), nxt)
            if kind == "service":
                if not prefix.objects:
                    self.error("E0406", f"service `{name}` needs a reply channel as its first "
                               f"object: `'{name}<z, ...>`", prefix.span)
                    return End()
                reply = self.operand(prefix.objects[0], env)
                if not isinstance(reply, int):
                    self.error("E0406", f"the reply channel of service `{name}` must be a "
                               "bound name", prefix.span)
                    return End()
                return Service(name, reply, self.operands(prefix.objects[1:], env), nxt)
            if kind == "signal":
                if prefix.objects:
                    self.error("E0407", f"signal `{name}` carries no objects", prefix.span)
                return SigOut(name, nxt)
            if kind == "query":
                self.error("E0403", f"`{name}` is a query, an input: write `{name}(x)`",
                           chan.span)
                return End()
            if name == "r":
                self.error("E0403", "`r` receives broadcasts; send them with `'b<...>`",
                           chan.span)
                return End()
        else:
            if name in env:
                return Recv(env[name], self.binds(prefix.binders, frame), nxt)
            if name == "r":
                return BRecv(self.binds(prefix.binders, frame), nxt)
            kind = self.ctx.interface.get(name)
            if kind == "query":
                return Query(name, self.binds(prefix.binders, frame), nxt)
            if kind == "signal":
                if prefix.binders:
                    self.error("E0407", f"signal `{name}` carries no objects", prefix.span)
                return SigIn(name, nxt)
            if kind in ("command", "service"):
                self.error("E0403", f"`{name}` is a {kind}, an output: write `'{name}`",
                           chan.span)
                return End()
            if name == "b":
                self.error("E0403", "`b` sends broadcasts; receive them with `r(...)`",
                           chan.span)
                return End()
        self.error("E0404", f"`{name}` is neither bound here nor a name of the interface "
                   "in force", chan.span)
        return End()

    def build_ops(self, behavior: str) -> None:
        build = self.builds[behavior]
        for index, st in enumerate(build.states):
            frame = self.ctx.frames[(behavior, st.definition)]
            op = self.op_of(behavior, build, index, st, frame)
            if op is not None:
                build.ops[index] = op

    def op_of(self, behavior: str, build: _BehaviorBuild, index: int, st: _Pending,
              frame: Frame) -> Op | None:
        proc, env, ch = st.proc, st.env, st.children
        if isinstance(proc, ast.Seq):
            return self.prefix_op(proc.prefix, env, frame, ch[0])
        if isinstance(proc, ast.Nil):
            return End()
        if isinstance(proc, ast.Par):
            return Fork(tuple(ch))
        if isinstance(proc, ast.Choice):
            timed = any(isinstance(b, ast.Seq) and isinstance(b.prefix, ast.After)
                        for b in proc.branches)
            sends = 0
            for branch in proc.branches:
                ok = (isinstance(branch, ast.Match) or isinstance(branch, ast.Seq)
                      and isinstance(branch.prefix, (ast.Input, ast.Tau, ast.After)))
                if (not ok and timed and isinstance(branch, ast.Seq)
                        and isinstance(branch.prefix, ast.Output)
                        and branch.prefix.channel.text in env):
                    sends += 1
                    ok = sends == 1
                if not ok:
                    self.error("E0408", "each branch of a choice must start with an input, "
                               "`tau`, a match or `after(t)` (or be one output beside an "
                               "`after(t)` branch)", branch.span)
            return Select(tuple(ch))
        if isinstance(proc, ast.Restrict):
            return Fresh(tuple(frame.binders[key(n.span)] for n in proc.names), ch[0])
        if isinstance(proc, ast.Match):
            arms: list[tuple[Operand, int]] = []
            default: int | None = None
            for arm, target in zip(proc.arms, ch):
                if arm.pattern is None:
                    if default is None:
                        default = target
                elif default is None:
                    arms.append((self.operand(arm.pattern, env), target))
            return Match(self.operand(proc.subject, env), tuple(arms), default)
        if isinstance(proc, ast.Call):
            return Call(self.ctx.calls[key(proc.span)], self.operands(proc.args, env))
        if isinstance(proc, ast.Repl):
            if isinstance(proc.body, ast.Call):
                called = self.ctx.calls[key(proc.body.span)]
                build.replicate_calls.append((index, called, self.operands(proc.body.args, env)))
                return None                      # filled in once every behavior is built
            if not (isinstance(proc.body, ast.Seq)
                    and isinstance(proc.body.prefix, (ast.Input, ast.After))):
                self.error("E0409", "replication must be input-guarded: `!x(y) . P`, "
                           "`!r(x) . P`, `!after(t) . P`, or `!A(...)` where A starts with an "
                           "input", proc.span)
                return End()
            return Replicate(ch[0])
        raise AssertionError(f"unknown process {type(proc).__name__}")

    # ------------------------------------------------------------ !A(args)
    def resolve_replicates(self) -> None:
        for build in self.builds.values():
            for index, target, args in build.replicate_calls:
                build.ops[index] = self.replicate_call(build.states[index], target, args)

    def replicate_call(self, st: _Pending, target: tuple[str, str],
                       args: tuple[Operand, ...]) -> Op:
        """``!A(args)``: follow A = B(...) = ... to the definition whose entry is an input."""
        for _ in range(MAX_CALL_CHAIN):
            tb = self.builds[target[0]]
            entry = tb.entries[target[1]]
            op = tb.ops.get(entry)
            if isinstance(op, INPUT_OPS):
                return Replicate(entry, target, args)
            if isinstance(op, Call):
                args = tuple(a if isinstance(a, Lit) else
                             args[a] if a < len(args) else Lit(False) for a in op.args)
                target = op.target
                continue
            break
        self.error("E0409", f"replication must be input-guarded: `{target[1]}` does not start "
                   "with an input", st.proc.span)
        return End()

    # ------------------------------------------------------------ tables
    def table(self, behavior: str) -> BehaviorTable:
        build = self.builds[behavior]
        states = tuple(State(st.name, st.line, build.ops[i]) for i, st in enumerate(build.states))
        definitions: dict[str, DefInfo] = {}
        for dname, d in self.ctx.program.definitions[behavior].items():
            frame = self.ctx.frames[(behavior, dname)]
            definitions[dname] = DefInfo(
                dname, build.entries[dname], tuple(p.text for p in d.params),
                tuple(frame.slots), d.span.line)
        out = sorted({s.op.name for s in states if isinstance(s.op, SigOut)})
        inp = sorted({s.op.name for s in states if isinstance(s.op, SigIn)})
        path = self.ctx.program.behaviors[behavior].span.path
        return BehaviorTable(behavior, definitions, states, tuple(out), tuple(inp), path)


def run(ctx: LowerContext) -> None:
    lw = _Lowerer(ctx)
    for behavior, definition in ctx.definitions():
        lw.number(behavior, definition)
    for behavior in ctx.program.definitions:
        if behavior in lw.builds:
            lw.build_ops(behavior)
    if not lw.failed:
        lw.resolve_replicates()
    if lw.failed:
        raise LoweringFailed
    for behavior in ctx.program.definitions:
        if behavior in lw.builds:
            ctx.behaviors[behavior] = lw.table(behavior)
