"""How vehicles exchange π messages: four message kinds and the endpoint
interface a transport provides to each vehicle.

* :class:`Offer` — vehicle ``src`` outputs ``values`` on ``chan`` to the
  vehicle ``dst`` it routes the name to; ``seq`` numbers ``src``'s offers.
  The receiving vehicle keeps the offer until one of its threads inputs on
  ``chan``, then answers with
* :class:`Taken` — from the receiver back to the offerer: the offer ``seq``
  has been received; the offering thread continues.  This pair is the
  synchronous point-to-point communication of ``docs/semantics.md``.
* :class:`Broadcast` — asynchronous, to every other vehicle in radio range.
* :class:`Withdraw` — from the offerer: an offer made by an output branch of a
  choice is given up because another branch (a timeout) was taken first.

A transport must deliver each Offer, Taken and Withdraw exactly once and in
order per pair of vehicles (the CAN transport does it with acknowledgements,
retransmission and duplicate detection); a Broadcast at most once.  A vehicle
never receives its own broadcast.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from picc.runtime.values import Chan, Value


@dataclass(frozen=True, slots=True)
class Offer:
    """A synchronous output from ``src`` to ``dst`` on ``chan``."""

    src: int
    dst: int
    seq: int
    chan: Chan
    values: tuple[Value, ...]


@dataclass(frozen=True, slots=True)
class Taken:
    """``src`` (the receiver) took ``dst``'s offer number ``seq``."""

    src: int
    dst: int
    seq: int


@dataclass(frozen=True, slots=True)
class Broadcast:
    """An ω-calculus broadcast from ``src``."""

    src: int
    values: tuple[Value, ...]


@dataclass(frozen=True, slots=True)
class Withdraw:
    """``src`` gives up its offer number ``seq`` to ``dst``: another branch of the
    choice the offer was made from was taken first (a timeout, an input).
    ``dst`` drops the offer if no thread took it yet; if one did, its Taken is
    already on the way and ``src`` counts it as late."""

    src: int
    dst: int
    seq: int


Message = Offer | Taken | Broadcast | Withdraw


class Endpoint(Protocol):
    """One vehicle's attachment to a transport."""

    address: int

    def send(self, message: Message, now: float) -> None:
        """Hand a message to the transport (at the end of a control period)."""
        ...

    def poll(self, now: float) -> Sequence[Message]:
        """The messages delivered to this vehicle since the last poll, in order."""
        ...

    def failed(self) -> Sequence[Offer | Taken | Withdraw]:
        """Messages the transport gave up on (no acknowledgement in time); drained on read."""
        ...
