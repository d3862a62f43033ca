"""Instances: which vehicles the closed system has, with their roles.

An instance comes from a command-line string or from a scenario TOML file.

String form: comma-separated items ``Role[@T][ xK]``::

    "Leader, Follower x2, Joiner"          # vehicles 1..4
    "Leader, Follower x2, Joiner@2 x2"     # two joiners whose join rule picks vehicle 2

Vehicles are numbered 1, 2, ... in the order written (their bus addresses in
the model).  ``@T`` fixes the join rule of a vehicle: its ``join_ok`` answers
``True`` for vehicle ``T`` only; without it the join rule picks, at the first
request, any follower (every choice is explored).  A follower starts with the
first leader of the instance in its leader register; leaders and joiners start
with none (``docs/semantics.md``).

Scenario form (the keys the verifier reads; others are ignored)::

    [[vehicle]]
    role = "Leader"
    [[vehicle]]
    role = "Joiner"
    join = 2          # optional: the join rule's pick (a vehicle's position, from 1)
    leader = 1        # optional: the initial leader register
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, replace
from typing import Any

_ITEM = re.compile(r"^\s*([A-Z][A-Za-z0-9_]*)\s*(?:@\s*([0-9]+))?\s*(?:[xX\*]\s*([0-9]+))?\s*$")


class InstanceError(ValueError):
    """The instance text or file is malformed; the message says where and why."""


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """One vehicle of the instance."""

    addr: int
    role: str
    leader: int | None = None        # initial leader register (a vehicle address)
    join: int | None = None          # the join rule's fixed pick, if any


@dataclass(frozen=True, slots=True)
class Instance:
    """The vehicles of a closed system, numbered from 1."""

    vehicles: tuple[VehicleSpec, ...]
    text: str = ""
    # an assumption about the environment (``--assume-never``): the automata's
    # guarded transitions that emit one of these signals never fire
    never: frozenset[str] = frozenset()

    def assumptions(self) -> list[str]:
        """The environment assumptions, one sentence each (empty: none)."""
        return [f"no automaton guard that emits `{s}` ever fires" for s in sorted(self.never)]

    def describe(self) -> str:
        parts = []
        for v in self.vehicles:
            extra = f"@{v.join}" if v.join is not None else ""
            parts.append(f"{v.addr}:{v.role}{extra}")
        return ", ".join(parts)


def guard_signals(table: Any) -> frozenset[str]:
    """The signals the automata of ``table`` emit on guarded transitions (the
    environment's moves, which ``--assume-never`` may switch off)."""
    return frozenset(e for a in table.automata.values() for m in a.modes.values()
                     for tr in m.transitions if tr.signal is None for e in tr.emits)


def assume_never(instance: Instance, table: Any, text: str) -> Instance:
    """``instance`` with the assumption ``--assume-never SIGNAL[,SIGNAL]``;
    :class:`InstanceError` for a signal no guarded transition emits."""
    names = frozenset(s.strip() for s in text.split(",") if s.strip())
    if not names:
        raise InstanceError("--assume-never needs a signal name")
    known = guard_signals(table)
    bad = sorted(names - known)
    if bad:
        raise InstanceError(f"--assume-never: no automaton guard emits {', '.join(bad)}; "
                            f"guards emit: {', '.join(sorted(known)) or 'nothing'}")
    return replace(instance, never=instance.never | names)


def _finish(items: list[tuple[str, int | None, int | None]], text: str) -> Instance:
    leader = next((i + 1 for i, (role, _, _) in enumerate(items) if role == "Leader"), None)
    vehicles = []
    for i, (role, join, ldr) in enumerate(items):
        if join is not None and not 1 <= join <= len(items):
            raise InstanceError(f"vehicle {i + 1} ({role}): join target {join} is not a vehicle "
                                f"of the instance (1..{len(items)})")
        if ldr is None and role == "Follower":
            ldr = leader
        vehicles.append(VehicleSpec(i + 1, role, ldr, join))
    if not vehicles:
        raise InstanceError("the instance has no vehicles")
    if len(vehicles) > 250:
        raise InstanceError(f"the instance has {len(vehicles)} vehicles; at most 250 fit on a bus")
    return Instance(tuple(vehicles), text)


def parse_instance(text: str) -> Instance:
    """``"Leader, Follower x2, Joiner@2"`` to an :class:`Instance`."""
    items: list[tuple[str, int | None, int | None]] = []
    for n, part in enumerate(text.split(","), 1):
        if not part.strip():
            raise InstanceError(f"item {n} of the instance is empty")
        m = _ITEM.match(part)
        if m is None:
            raise InstanceError(f"item {n} `{part.strip()}`: expected `Role`, `Role xK` or "
                                "`Role@T xK` (a role name starting with an upper-case letter)")
        count = int(m.group(3)) if m.group(3) else 1
        if count < 1 or count > 250:
            raise InstanceError(f"item {n} `{part.strip()}`: count must be 1..250")
        join = int(m.group(2)) if m.group(2) else None
        items.extend([(m.group(1), join, None)] * count)
    return _finish(items, text)


def load_scenario(path: str) -> Instance:
    """The vehicles of a scenario TOML file: ``[[vehicles]]`` (the simulator's
    format: ``name``, ``role``, ``leader`` by name, optional ``address``) or
    ``[[vehicle]]`` tables; optional ``join`` (a vehicle's name or number)
    fixes the join rule's pick.  Vehicles are numbered as the simulator
    addresses them: by ``address`` where given, else in order from 1."""
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise InstanceError(f"{path}: cannot read the scenario: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise InstanceError(f"{path}: not valid TOML: {e}") from None
    raw = data.get("vehicles", data.get("vehicle"))
    if not isinstance(raw, list) or not raw:
        raise InstanceError(f"{path}: the scenario has no [[vehicles]] tables")
    for i, v in enumerate(raw, 1):
        if not isinstance(v, dict) or not isinstance(v.get("role"), str):
            raise InstanceError(f"{path}: vehicle {i} has no `role` string")
    # addresses as the simulator gives them
    used = {v["address"] for v in raw if isinstance(v.get("address"), int)}
    addrs: list[int] = []
    nxt = 1
    for v in raw:
        if isinstance(v.get("address"), int):
            addrs.append(v["address"])
            continue
        while nxt in used:
            nxt += 1
        addrs.append(nxt)
        used.add(nxt)
    if sorted(addrs) != list(range(1, len(raw) + 1)):
        raise InstanceError(f"{path}: the verifier numbers vehicles 1..{len(raw)}; "
                            f"the scenario's addresses are {sorted(addrs)}")
    by_name = {v.get("name", str(i + 1)): addrs[i] for i, v in enumerate(raw)}

    def ref(i: int, key: str) -> int | None:
        val = raw[i].get(key)
        if val is None:
            return None
        if isinstance(val, bool) or not isinstance(val, (int, str)):
            raise InstanceError(f"{path}: vehicle {i + 1}: `{key}` must name a vehicle")
        if isinstance(val, str):
            if val not in by_name:
                raise InstanceError(f"{path}: vehicle {i + 1}: `{key}` names no vehicle `{val}`")
            return by_name[val]
        return val

    rows = sorted(range(len(raw)), key=lambda i: addrs[i])
    items = [(raw[i]["role"], ref(i, "join"), ref(i, "leader")) for i in rows]
    return _finish(items, path)
