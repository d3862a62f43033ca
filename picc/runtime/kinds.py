"""What kind of value each received value must be: the runtime's (and the
verifier's) defence against values that do not fit their use.

A π name is untyped on the wire: a frame can carry a vehicle identifier where
the receiving process will use the value as a channel, a boolean where it
will hand it to ``'set_ldr<v>`` as a vehicle, or the wrong number of values.
Taking such a message would make the receiving thread fail later, at the use.
So a receiving state checks, before it takes a message, that every value has
the kind its continuation needs; a message that does not fit is dropped and
counted (``Stats.rejected``), and the thread keeps waiting
(``docs/semantics.md``, "Values that do not fit").

:func:`receive_kinds` computes, once per program, the kind required of each
value bound by each receiving state (:class:`~picc.runtime.ir.Recv`,
:class:`~picc.runtime.ir.BRecv`): the join of its uses along every path of the
state tables until the slot is bound again --

* ``"chan"``: the channel of an output or an input, the reply channel of a
  service, or an interface argument of type ``name``;
* ``"vehicle"`` / ``"bool"``: an interface argument of that type (``'set_ldr<v>``,
  ``'join_ok<z, id>``); ``"bool"`` also for the subject of a match whose arms
  are all ``True``/``False``;
* ``""``: anything (sent on, matched, never used, or used in two ways).

Uses reached through calls count: an argument needs what the callee's
parameter needs (a fixed point over the program's definitions).
"""

from __future__ import annotations

from collections.abc import Mapping

from picc.runtime.ir import (
    After,
    Bcast,
    BRecv,
    Call,
    Command,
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
from picc.runtime.values import Chan, Vid

CHAN, VEHICLE, BOOL, ANY = "chan", "vehicle", "bool", ""
_CONFLICT = "?"                       # used in two ways: checked at no receipt
_OF_TYPE = {"name": CHAN, "vehicle": VEHICLE, "bool": BOOL}
_PY = {CHAN: Chan, VEHICLE: Vid, BOOL: bool}

Kinds = tuple[str, ...]


def _join(a: str | None, b: str) -> str:
    if a is None or a == b:
        return b
    return _CONFLICT


def _typed(args: tuple[object, ...], types: tuple[str, ...]) -> list[tuple[int, str]]:
    return [(a, _OF_TYPE[t]) for a, t in zip(args, types)
            if type(a) is int and t in _OF_TYPE]


def _local(op: Op, types: Mapping[str, tuple[str, ...]]) -> tuple[list[tuple[int, str]],
                                                                  tuple[int, ...],
                                                                  tuple[int, ...]]:
    """(uses with the kind they need, slots the op binds, successors in the same frame)."""
    tp = type(op)
    if tp is Send:
        assert isinstance(op, Send)
        return [(op.chan, CHAN)], (), (op.next,)
    if tp is Recv:
        assert isinstance(op, Recv)
        return [(op.chan, CHAN)], op.binds, (op.next,)
    if tp is BRecv:
        assert isinstance(op, BRecv)
        return [], op.binds, (op.next,)
    if tp is Service:
        assert isinstance(op, Service)
        return [(op.reply, CHAN), *_typed(op.args, types.get(op.name, ()))], (), (op.next,)
    if tp is Command:
        assert isinstance(op, Command)
        return _typed(op.args, types.get(op.name, ())), (), (op.next,)
    if tp is Query:
        assert isinstance(op, Query)
        return [], op.binds, (op.next,)
    if tp is Fresh:
        assert isinstance(op, Fresh)
        return [], op.slots, (op.next,)
    if tp in (Bcast, SigOut, SigIn, Tau, After):
        return [], (), (op.next,)  # type: ignore[union-attr]
    if tp is Fork:
        assert isinstance(op, Fork)
        return [], (), op.branches
    if tp is Select:
        assert isinstance(op, Select)
        return [], (), op.branches
    if tp is Match:
        assert isinstance(op, Match)
        nxt = tuple(t for _, t in op.arms)
        # matched against True/False only: the subject is used as a boolean
        uses = ([(op.subject, BOOL)] if type(op.subject) is int and op.arms
                and all(type(v) is Lit for v, _ in op.arms) else [])
        return uses, (), nxt + ((op.default,) if op.default is not None else ())
    if tp is Replicate:
        assert isinstance(op, Replicate)
        return [], (), (op.guard,) if op.target is None else ()
    return [], (), ()                  # Call (handled apart), End


# the last programs analysed (a fleet's vehicles share one program): id -> (program, kinds);
# the program is kept so that its id cannot be reused while it is here
_CACHE: dict[int, tuple[ProgramTable, dict[tuple[str, int], Kinds]]] = {}
_CACHE_SIZE = 8


def receive_kinds(program: ProgramTable) -> dict[tuple[str, int], Kinds]:
    """``(behavior, state index) -> kinds`` for every Recv / BRecv state
    (computed once per program; the result is shared, do not change it)."""
    hit = _CACHE.get(id(program))
    if hit is not None and hit[0] is program:
        return hit[1]
    kinds = _receive_kinds(program)
    if len(_CACHE) >= _CACHE_SIZE:
        del _CACHE[next(iter(_CACHE))]
    _CACHE[id(program)] = (program, kinds)
    return kinds


def _receive_kinds(program: ProgramTable) -> dict[tuple[str, int], Kinds]:
    types = program.types
    need: dict[tuple[str, int], dict[int, str]] = {}
    local: dict[tuple[str, int], tuple[list[tuple[int, str]], tuple[int, ...],
                                       tuple[int, ...]]] = {}
    calls: dict[tuple[str, int], tuple[tuple[str, int], tuple[object, ...]]] = {}
    preds: dict[tuple[str, int], list[tuple[str, int]]] = {}
    for b in program.behaviors.values():
        for i, st in enumerate(b.states):
            k = (b.name, i)
            need[k] = {}
            op = st.op
            local[k] = _local(op, types)
            if type(op) is Call:
                assert isinstance(op, Call)
                target = program.behaviors[op.target[0]]
                callee = (op.target[0], target.definitions[op.target[1]].entry)
                calls[k] = (callee, op.args)
                preds.setdefault(callee, []).append(k)
            elif type(op) is Replicate:
                assert isinstance(op, Replicate)
                if op.target is not None:
                    calls[k] = ((op.target[0], op.guard), op.args)
                    preds.setdefault((op.target[0], op.guard), []).append(k)
            for s in local[k][2]:
                preds.setdefault((b.name, s), []).append(k)
    for k, (uses, _, _) in local.items():
        for slot, kind in uses:
            need[k][slot] = _join(need[k].get(slot), kind)
    # backward propagation to a fixed point; each (state, slot) changes at most twice
    work = list(need)
    while work:
        k = work.pop()
        mine = need[k]
        for p in preds.get(k, ()):
            theirs = need[p]
            changed = False
            if p in calls and calls[p][0] == k:
                # a call: argument i of the caller needs what parameter slot i needs
                for i, a in enumerate(calls[p][1]):
                    if type(a) is int and i in mine:
                        j = _join(theirs.get(a), mine[i])
                        if theirs.get(a) != j:
                            theirs[a] = j
                            changed = True
            else:
                binds = local[p][1]
                for slot, kind in mine.items():
                    if slot in binds:
                        continue
                    j = _join(theirs.get(slot), kind)
                    if theirs.get(slot) != j:
                        theirs[slot] = j
                        changed = True
            if changed:
                work.append(p)
    out: dict[tuple[str, int], Kinds] = {}
    for b in program.behaviors.values():
        for i, st in enumerate(b.states):
            op = st.op
            if isinstance(op, (Recv, BRecv)):
                later = need[(b.name, op.next)]
                wanted = [later.get(s, ANY) for s in op.binds]
                out[(b.name, i)] = tuple(ANY if w == _CONFLICT else w for w in wanted)
    return out


def fits(kinds: Kinds, values: tuple[object, ...]) -> bool:
    """Whether ``values`` can be bound by a state needing ``kinds``: the same
    number, each of the kind needed (``""`` takes anything)."""
    if len(kinds) != len(values):
        return False
    for k, v in zip(kinds, values):
        if k and type(v) is not _PY[k]:
            return False
    return True


__all__ = ["ANY", "BOOL", "CHAN", "VEHICLE", "Kinds", "fits", "receive_kinds"]
