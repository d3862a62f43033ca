"""Counterexample files (``picc verify --counterexample FILE``): steps people
read and the steps as data, which ``picc replay`` runs the generated
controllers through.

A step (a label of :mod:`picc.verify.step` or, under the periodic schedule, a
period of :mod:`picc.verify.periodic`) is a tuple of strings, numbers,
booleans, ``None``, names and transitions; in JSON a tuple is a list, a name
``{"chan": [owner, serial]}``, a vehicle identifier ``{"vid": addr}`` and an
automaton transition ``{"transition": [automaton, mode, index]}``.  The file
also carries the SHA-256 of the spec's text, so that a counterexample is not
replayed against another spec.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from picc.runtime.ir import ProgramTable, TransitionTable
from picc.runtime.values import Chan, Vid


class CounterexampleError(ValueError):
    """The file is not a counterexample of this spec; the message says why."""


def spec_digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def encode(table: ProgramTable, lab: Any) -> Any:
    places = {id(tr): (an, mn, k) for an, at in table.automata.items()
              for mn, mt in at.modes.items() for k, tr in enumerate(mt.transitions)}

    def enc(v: Any) -> Any:
        if isinstance(v, tuple):
            return [enc(x) for x in v]
        if isinstance(v, Chan):
            return {"chan": [v.owner, v.serial]}
        if isinstance(v, Vid):
            return {"vid": v.addr}
        if isinstance(v, TransitionTable):
            return {"transition": list(places[id(v)])}
        if v is None or isinstance(v, (bool, int, float, str)):
            return v
        raise TypeError(f"cannot write {v!r} in a counterexample")
    return enc(lab)


def decode(table: ProgramTable, data: Any, where: str) -> Any:
    """A step from its JSON form; CounterexampleError names what does not fit."""

    def dec(v: Any) -> Any:
        if isinstance(v, list):
            return tuple(dec(x) for x in v)
        if isinstance(v, dict):
            if set(v) == {"chan"} and _ints(v["chan"], 2):
                return Chan(v["chan"][0], v["chan"][1])
            if set(v) == {"vid"} and isinstance(v["vid"], int) and not isinstance(v["vid"], bool):
                return Vid(v["vid"])
            if set(v) == {"transition"} and isinstance(v["transition"], list) \
                    and len(v["transition"]) == 3:
                an, mn, k = v["transition"]
                at = table.automata.get(an) if isinstance(an, str) else None
                mt = at.modes.get(mn) if at is not None and isinstance(mn, str) else None
                if mt is None or not isinstance(k, int) or not 0 <= k < len(mt.transitions):
                    raise CounterexampleError(
                        f"{where}: transition {v['transition']} is not one of this spec's "
                        "automata")
                return mt.transitions[k]
            raise CounterexampleError(f"{where}: unknown value {json.dumps(v)[:80]}")
        return v
    return dec(data)


def _ints(v: Any, n: int) -> bool:
    return isinstance(v, list) and len(v) == n and all(
        isinstance(x, int) and not isinstance(x, bool) for x in v)


def check_steps(table: ProgramTable, labels: list[Any], n_vehicles: int, where: str) -> None:
    """Every step names vehicles of the instance and states of this spec's behaviors."""
    def check(lab: Any, at: str) -> None:
        if not isinstance(lab, tuple) or not lab or not isinstance(lab[0], str):
            raise CounterexampleError(f"{at}: not a step")
        if len(lab) < 2 or not isinstance(lab[1], int) or not 1 <= lab[1] <= n_vehicles:
            raise CounterexampleError(f"{at}: no vehicle {lab[1:2]} in the instance")
        if lab[0] == "period":
            if len(lab) != 6 or not isinstance(lab[4], tuple):
                raise CounterexampleError(f"{at}: a period must have 6 fields")
            for k, sub in enumerate(lab[4], 1):
                check(sub, f"{at}, step {k}")
            return
        # (behavior, state) pairs sit at fixed places by kind
        spots = {"send": [(3, 4), (7, 8)], "offer": [(3, 4)], "race": [(6, 7)],
                 "answer": [(5, 6)]}.get(lab[0], [(2, 3)])
        if lab[0] in ("guard", "discard", "crash"):
            spots = []
        for b, s in spots:
            if len(lab) <= s:
                raise CounterexampleError(f"{at}: a `{lab[0]}` step is too short")
            beh, st = lab[b], lab[s]
            bt = table.behaviors.get(beh) if isinstance(beh, str) else None
            if bt is None or not isinstance(st, int) or not 0 <= st < len(bt.states):
                raise CounterexampleError(
                    f"{at}: {beh!r} state {st!r} is not a state of this spec's behaviors")
    for n, lab in enumerate(labels, 1):
        check(lab, f"{where}, step {n}")
