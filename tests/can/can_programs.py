"""Hand-built ProgramTables for CAN tests: polyadic messages (CAN FD) and
specs whose messages cannot be laid out."""

from __future__ import annotations

from picc.runtime import ir
from picc.runtime.ir import Bcast, BRecv, DefInfo, End, ProgramTable, Recv, Send, State


def program_of(ops: list[ir.Op], name: str = "P") -> ProgramTable:
    states = tuple(State(f"{name}.{i}", i + 1, op) for i, op in enumerate(ops)) + (
        State(f"{name}.end", len(ops) + 1, End()),)
    beh = ir.BehaviorTable(name, {name: DefInfo(name, 0, (), ("c", "v"), 1)}, states, (), (),
                           path="<test>.pi")
    return ProgramTable({name: beh}, {}, {}, {}, "<test>.pi", "0" * 64)


def polyadic() -> ProgramTable:
    """Offers of 2 and 18 values (CAN FD 12 and 64 bytes), a broadcast of 3."""
    n = 1
    return program_of([
        Send(0, (1, 1), n), Recv(0, (1, 1), n + 1), Send(0, (1,) * 18, n + 2),
        Bcast((1, 1, 1), n + 3), BRecv((1, 1, 1), n + 4)])
