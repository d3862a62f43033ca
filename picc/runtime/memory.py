"""An in-memory transport for tests and the simulator: reliable, in order,
one control period of latency.

A message handed over with ``send(message, now)`` is delivered by the first
``poll(later)`` with ``later > now`` — so when every vehicle steps with the
same ``now``, what is sent in period *k* arrives in period *k + 1*, whatever
order the vehicles step in.  Messages sent at the same ``now`` arrive ordered
by sender address (as if the bus arbitrated by address), each sender's in the
order it sent them — so a run does not depend on the order in which the
vehicles are stepped within a period.  Offers, Takens and Withdraws go to ``dst`` only (an unknown
``dst`` makes the message *failed* at the sender); a broadcast goes to every
other attached endpoint within ``radio_range_m`` of the sender (all of them
when no range or no ``position`` function is given), positions taken when
the broadcast is sent.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from picc.runtime.transport import Broadcast, Message, Offer, Taken, Withdraw


class MemoryEndpoint:
    """One vehicle's attachment to a :class:`MemoryTransport`."""

    __slots__ = ("_failed", "_inbox", "address", "transport")

    def __init__(self, address: int, transport: MemoryTransport) -> None:
        self.address = address
        self.transport = transport
        self._inbox: list[tuple[float, int, int, Message]] = []   # (sent, src, n, message)
        self._failed: list[Offer | Taken | Withdraw] = []

    def send(self, message: Message, now: float) -> None:
        self.transport._route(self, message, now)

    def poll(self, now: float) -> Sequence[Message]:
        inbox = self._inbox
        if not inbox:
            return ()
        n = 0
        for entry in inbox:
            if entry[0] >= now:
                break
            n += 1
        if not n:
            return ()
        ready = inbox[:n]
        del inbox[:n]
        if n > 1:
            ready.sort(key=lambda e: (e[0], e[1], e[2]))
        return [e[3] for e in ready]

    def failed(self) -> Sequence[Offer | Taken | Withdraw]:
        if not self._failed:
            return ()
        out, self._failed = self._failed, []
        return out


class MemoryTransport:
    """A bus in memory; :meth:`endpoint` attaches a vehicle by address."""

    def __init__(self, radio_range_m: float | None = None,
                 position: Callable[[int], float] | None = None) -> None:
        self.radio_range_m = radio_range_m
        self.position = position
        self.endpoints: dict[int, MemoryEndpoint] = {}
        self.log: list[tuple[float, Message]] = []     # every message sent, in order
        self.keep_log = True
        self._n = 0                                     # messages sent so far

    def endpoint(self, address: int) -> MemoryEndpoint:
        if address in self.endpoints:
            raise ValueError(f"address {address} is already attached")
        ep = self.endpoints[address] = MemoryEndpoint(address, self)
        return ep

    def _route(self, src: MemoryEndpoint, m: Message, now: float) -> None:
        if self.keep_log:
            self.log.append((now, m))
        self._n += 1
        entry = (now, src.address, self._n, m)
        if type(m) is Broadcast:
            rng, pos = self.radio_range_m, self.position
            here = pos(src.address) if rng is not None and pos is not None else 0.0
            for addr, ep in self.endpoints.items():
                if addr == src.address:
                    continue
                if rng is not None and pos is not None and abs(pos(addr) - here) > rng:
                    continue
                ep._inbox.append(entry)
            return
        assert isinstance(m, (Offer, Taken, Withdraw))
        dst = self.endpoints.get(m.dst)
        if dst is None:
            src._failed.append(m)
        else:
            dst._inbox.append(entry)
