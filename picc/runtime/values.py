"""π values at run time: channels, vehicle identifiers and booleans.

A value is one of

* :class:`Chan` — a name made by ``(new x)``: ``(owner, serial)`` where
  ``owner`` is the address of the vehicle that made it and ``serial`` counts
  the names that vehicle has made, so no two are ever equal, across vehicles
  and across copies of a replicated process;
* :class:`Vid` — a vehicle identifier (what ``get_id`` answers), by address;
* ``True`` / ``False``.

Both classes are NamedTuples: hashable, ordered, cheap to compare and copy.
"""

from __future__ import annotations

from typing import NamedTuple


class Chan(NamedTuple):
    """A fresh name: made by vehicle ``owner`` as its ``serial``-th name."""

    owner: int
    serial: int

    def __repr__(self) -> str:
        return f"Chan({self.owner}, {self.serial})"


class Vid(NamedTuple):
    """A vehicle identifier, by the vehicle's bus address (0-253)."""

    addr: int

    def __repr__(self) -> str:
        return f"Vid({self.addr})"


Value = Chan | Vid | bool


def show(v: Value | None) -> str:
    """A value as people read it in traces: ``c3.7``, ``V3``, ``True``."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, Chan):
        return f"c{v.owner}.{v.serial}"
    return f"V{v.addr}"
