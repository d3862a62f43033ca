"""Each state's operation shown back in the spec's notation, for the comment
beside it in the generated table (``y(nldr)``, ``'set_ldr<nldr>``, ``Align(y)``)."""

from __future__ import annotations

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


def _v(o: Operand, slots: tuple[str, ...]) -> str:
    if isinstance(o, Lit):
        return "True" if o.value else "False"
    return slots[o] if 0 <= o < len(slots) else f"slot{o}"


def _objs(args: tuple[Operand, ...], slots: tuple[str, ...]) -> str:
    return f"<{', '.join(_v(a, slots) for a in args)}>" if args else ""


def _binds(binds: tuple[int, ...], slots: tuple[str, ...]) -> str:
    return f"({', '.join(_v(b, slots) for b in binds)})" if binds else ""


def _at(states: tuple[State, ...], i: int) -> str:
    return states[i].name if 0 <= i < len(states) else f"#{i}"


def show(op: Op, slots: tuple[str, ...], states: tuple[State, ...]) -> str:
    """The π term of one state, its continuation left out (``...``) or named."""
    if isinstance(op, Send):
        return f"'{_v(op.chan, slots)}{_objs(op.args, slots)}"
    if isinstance(op, Recv):
        return f"{_v(op.chan, slots)}{_binds(op.binds, slots)}"
    if isinstance(op, Bcast):
        return f"'b{_objs(op.args, slots)}"
    if isinstance(op, BRecv):
        return f"r{_binds(op.binds, slots)}"
    if isinstance(op, Command):
        return f"'{op.name}{_objs(op.args, slots)}  [command]"
    if isinstance(op, Query):
        return f"{op.name}{_binds(op.binds, slots)}  [query]"
    if isinstance(op, Service):
        return f"'{op.name}{_objs((op.reply, *op.args), slots)}  [service]"
    if isinstance(op, SigOut):
        return f"'{op.name}  [signal to the automaton]"
    if isinstance(op, SigIn):
        return f"{op.name}  [signal from the automaton]"
    if isinstance(op, Tau):
        return "tau"
    if isinstance(op, After):
        return f"after({op.seconds!r})"
    if isinstance(op, Fresh):
        return f"(new {', '.join(_v(s, slots) for s in op.slots)})"
    if isinstance(op, Fork):
        return " || ".join(_at(states, b) for b in op.branches)
    if isinstance(op, Select):
        return " + ".join(_at(states, b) for b in op.branches)
    if isinstance(op, Replicate):
        if op.target is not None:
            args = ", ".join(_v(a, slots) for a in op.args)
            return f"!{op.target[1]}({args})" if op.args else f"!{op.target[1]}"
        return f"!{_at(states, op.guard)}"
    if isinstance(op, Match):
        arms = [f"{_v(v, slots)} => {_at(states, t)}" for v, t in op.arms]
        if op.default is not None:
            arms.append(f"_ => {_at(states, op.default)}")
        return f"{_v(op.subject, slots)}:[{', '.join(arms)}]"
    if isinstance(op, Call):
        name = op.target[1]
        args = ", ".join(_v(a, slots) for a in op.args)
        return f"{name}({args})" if op.args else name
    if isinstance(op, End):
        return "0"
    raise TypeError(f"unknown operation {type(op).__name__}")
