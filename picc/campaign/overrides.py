"""Scenario values by dotted key: ``defaults.speed_m_s``, ``vehicles[2].car``,
``can.faults[0].probability``, ``vehicles[0].speed_profile.decel_m_s2``.

An override is set into the scenario's parsed TOML (a plain dict), never into
a checked :class:`picc.sim.scenario.Scenario`: the normal scenario reader then
checks the result, so a campaign can set any value a scenario has (and gets
the reader's own diagnostics when a value is wrong).  Tables on the way are
made when missing; an array index must exist, or be the array's length when
the path goes on into a new table (``can.faults[0].kind`` on an empty
``can.faults``)."""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

_SEGMENT = re.compile(r"([A-Za-z0-9_\-]+)((?:\[\d+\])*)")


class OverrideError(ValueError):
    """A dotted key that does not fit the scenario."""


def parse_path(path: str) -> list[str | int]:
    """``"can.faults[0].probability"`` → ``["can", "faults", 0, "probability"]``."""
    out: list[str | int] = []
    if not path:
        raise OverrideError("an empty key")
    for part in path.split("."):
        m = _SEGMENT.fullmatch(part)
        if not m:
            raise OverrideError(f"`{path}` is not a dotted key (names of letters, digits, "
                                "`_` and `-`, joined by `.`, each with optional [index]es)")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def set_value(data: dict[str, Any], path: str, value: Any) -> None:
    """Set ``value`` at ``path`` in ``data`` (in place)."""
    parts = parse_path(path)
    node: Any = data
    for k, (part, nxt) in enumerate(zip(parts, parts[1:] + [None])):
        last = nxt is None
        where = _show(parts[:k + 1])
        if isinstance(part, int):
            if not isinstance(node, list):
                raise OverrideError(f"`{_show(parts[:k])}` is not an array (in `{path}`)")
            if part > len(node) or (part == len(node) and last):
                raise OverrideError(f"`{where}`: `{_show(parts[:k])}` has {len(node)} "
                                    f"entr{'y' if len(node) == 1 else 'ies'} (in `{path}`)")
            if part == len(node):
                node.append({} if isinstance(nxt, str) else [])
        else:
            if not isinstance(node, dict):
                raise OverrideError(f"`{_show(parts[:k]) or '(top)'}` is not a table "
                                    f"(in `{path}`)")
            if not last and part not in node:
                node[part] = [] if isinstance(nxt, int) else {}
        if last:
            node[part] = copy.deepcopy(value)
        else:
            node = node[part]


def get_value(data: Mapping[str, Any], path: str) -> Any:
    """The value at ``path``; KeyError if there is none."""
    node: Any = data
    for part in parse_path(path):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            raise KeyError(path) from None
    return node


def apply(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``data`` with every override set, in order."""
    out = copy.deepcopy(dict(data))
    for path, value in overrides.items():
        set_value(out, path, value)
    return out


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys: ``{defaults = {car = "x5"}}`` →
    ``{"defaults.car": "x5"}``; arrays and scalars are values."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def _show(parts: list[str | int]) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else (("." if s else "") + p)
    return s
