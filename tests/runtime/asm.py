"""A tiny assembler for hand-written state tables (tests only).

    a = Asm("Follower")
    a.define("Follow", [], [], line=22)
    a.op(Command("keep_dist", (), NEXT), line=22)
    a.op(Call(("Follower", "Follow"), ()), line=22)

``NEXT`` (-1) as a successor means "the state after this one"; a string
successor is a label set with ``op(..., label=...)`` and resolved by
:meth:`Asm.build`.  ``v(name)`` is the slot of a name in the current
definition.
"""

from __future__ import annotations

import dataclasses

from picc.runtime.ir import (
    BehaviorTable,
    DefInfo,
    Fork,
    Match,
    Replicate,
    Select,
    State,
)

NEXT = -1


class Asm:
    def __init__(self, behavior: str) -> None:
        self.behavior = behavior
        self.ops: list[tuple[str, int, object]] = []
        self.labels: dict[str, int] = {}
        self.defs: dict[str, DefInfo] = {}
        self._cur = ""
        self._k = 0
        self._slots: dict[str, int] = {}
        self.signals_out: list[str] = []
        self.signals_in: list[str] = []

    def define(self, name: str, params: list[str], locals_: list[str], line: int) -> None:
        self._cur, self._k = name, 0
        slots = list(params) + list(locals_)
        self._slots = {n: i for i, n in enumerate(slots)}
        self.defs[name] = DefInfo(name, len(self.ops), tuple(params), tuple(slots), line)

    def v(self, name: str) -> int:
        return self._slots[name]

    def label(self, name: str) -> str:
        return f"{self._cur}:{name}"

    def op(self, op: object, line: int, label: str | None = None) -> int:
        idx = len(self.ops)
        if label is not None:
            self.labels[f"{self._cur}:{label}"] = idx
        # named like picc.lower's states: the entry carries the definition's name
        self.ops.append((f"{self._cur}.{self._k}" if self._k else self._cur, line, op))
        self._k += 1
        return idx

    def _res(self, x: object, i: int) -> object:
        if x == NEXT:
            return i + 1
        if isinstance(x, str):
            return self.labels[x]
        return x

    def build(self) -> BehaviorTable:
        states = []
        for i, (name, line, op) in enumerate(self.ops):
            if isinstance(op, Fork):
                op = Fork(tuple(self._res(b, i) for b in op.branches))  # type: ignore[misc]
            elif isinstance(op, Select):
                op = Select(tuple(self._res(b, i) for b in op.branches))  # type: ignore[misc]
            elif isinstance(op, Match):
                op = Match(op.subject, tuple((o, self._res(s, i)) for o, s in op.arms),  # type: ignore[misc]
                           None if op.default is None else self._res(op.default, i))  # type: ignore[arg-type]
            elif isinstance(op, Replicate):
                op = dataclasses.replace(op, guard=self._res(op.guard, i))
            elif hasattr(op, "next"):
                op = dataclasses.replace(op, next=self._res(op.next, i))  # type: ignore[arg-type]
            states.append(State(name, line, op))  # type: ignore[arg-type]
        return BehaviorTable(self.behavior, dict(self.defs), tuple(states),
                             tuple(self.signals_out), tuple(self.signals_in), "test.pi")
