"""picc's runtime: the library compiled controllers call (see ``docs/runtime.md``).

:class:`Vehicle` runs a compiled program's state tables one control period at
a time; :class:`MemoryTransport` connects vehicles in memory; the CAN
transport (``picc.can``) provides the same :class:`~picc.runtime.transport.Endpoint`.
"""

from __future__ import annotations

from picc.runtime.engine import Thread, Vehicle
from picc.runtime.io import (
    NO_LAW,
    LawCall,
    LowLevel,
    ModeChange,
    ServiceRequest,
    StaticObservations,
    Stats,
    StepOutput,
)
from picc.runtime.ir import Observations, ProgramTable
from picc.runtime.memory import MemoryEndpoint, MemoryTransport
from picc.runtime.trace import EVENT_KINDS, Event, format_event
from picc.runtime.transport import Broadcast, Endpoint, Message, Offer, Taken, Withdraw
from picc.runtime.values import Chan, Value, Vid, show

__all__ = [
    "EVENT_KINDS",
    "NO_LAW",
    "Broadcast",
    "Chan",
    "Endpoint",
    "Event",
    "LawCall",
    "LowLevel",
    "MemoryEndpoint",
    "MemoryTransport",
    "Message",
    "ModeChange",
    "Observations",
    "Offer",
    "ProgramTable",
    "ServiceRequest",
    "StaticObservations",
    "Stats",
    "StepOutput",
    "Taken",
    "Thread",
    "Value",
    "Vehicle",
    "Vid",
    "Withdraw",
    "format_event",
    "show",
]
