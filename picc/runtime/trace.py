"""π-level events: what a vehicle did in one control period, for traces,
tests and the simulator's logs.

An :class:`Event` (an immutable NamedTuple) is made only when the vehicle
runs with ``trace=True``; each
carries the spec line of the state that produced it.  ``kind`` is one of
:data:`EVENT_KINDS`.
"""

from __future__ import annotations

from typing import NamedTuple

from picc.runtime.values import Chan, Value, show

EVENT_KINDS = (
    "send",      # a point-to-point output: synchronised locally, or offered to ``peer``
    "recv",      # a point-to-point input: from a local thread or a remote ``peer``
    "bcast",     # a broadcast sent
    "brecv",     # a broadcast received (``peer`` is the sender)
    "command",   # an interface command (``name``)
    "query",     # an interface query and its answer (``values``)
    "service",   # a service request (``values`` = args, ``chan`` = reply channel)
    "answer",    # a service answer delivered on the reply channel
    "sig_out",   # a signal handed to the automaton
    "sig_in",    # an automaton signal taken by a thread
    "role",      # the vehicle's role changed (``name`` = new role)
    "fresh",     # fresh names made (``values``)
    "timeout",   # an after(t) fired: a choice's timeout branch, a delay, a timed replication
    "withdraw",  # an output branch's offer to ``peer`` given up (another branch was taken)
)


class Event(NamedTuple):
    """One π-level action of vehicle ``vehicle`` (its address) at ``time`` [s].

    A NamedTuple (immutable, cheap to make: a vehicle makes several per period)."""

    kind: str
    time: float
    vehicle: int
    behavior: str
    state: str
    line: int
    thread: int
    name: str | None = None          # interface name (command, query, service, signal, role)
    chan: Chan | None = None
    peer: int | None = None          # the other vehicle; own address for a local synchronisation
    values: tuple[Value, ...] = ()

    def __str__(self) -> str:
        return format_event(self)


def format_event(e: Event) -> str:
    """``t=0.300 V2 Follower/Ident.2 @12 send c1.1 -> V1 <V2>`` and the like."""
    parts = [f"t={e.time:.3f}", f"V{e.vehicle}", f"{e.behavior}/{e.state}", f"@{e.line}", e.kind]
    if e.name is not None:
        parts.append(e.name)
    if e.chan is not None:
        parts.append(show(e.chan))
    if e.peer is not None:
        parts.append(("<- " if e.kind in ("recv", "brecv") else "-> ") + f"V{e.peer}")
    if e.values:
        parts.append("<" + ", ".join(show(v) for v in e.values) + ">")
    return " ".join(parts)
