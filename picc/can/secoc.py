"""Authenticated frames after AUTOSAR SecOC's ideas, and per-source rate limits.

A **secured frame** carries the frame's own payload (the *authentic PDU*,
exactly as ``can_interface`` encodes it), then a **truncated freshness
value** and a **truncated MAC**, then zero padding up to the CAN FD length::

    | authentic PDU (n bytes) | FV: low fv_bytes of the freshness | MAC: mac_bytes | 0 pad |

* **MAC** = the first ``mac_bytes`` (4: 32 bits) of HMAC-SHA256 under the
  platoon's key over ``CAN ID (4 bytes, big-endian) || PDU || full freshness
  (8 bytes, big-endian)``.  The ID is inside the MAC, so a frame cannot be
  moved to another message, source or destination; the full freshness is
  inside it though only its low bits travel.
* **Freshness** is time-based: the sender's clock in ticks of 1/16384 s,
  kept strictly increasing per sender (two frames in one tick take the next
  ticks).  The receiver rebuilds the full value from the low ``fv_bytes``
  (2: a 4 s cycle) as the one nearest its own clock, and accepts a frame
  only if that value is within ``window_s`` (1 s) of its clock **and** above
  the last value it accepted from that source.  So a replay is refused
  whether it comes 10 ms later (not above the last) or 10 s later (outside
  the window), and a receiver that missed frames (out of radio range) never
  loses synchronisation: the clock, not a counter, carries it.  Clocks of
  vehicles (GNSS time) must agree to well within ``window_s``.
* What the receiver drops is counted by reason: ``auth_short`` (too short to
  be secured), ``auth_padding`` (non-zero padding), ``auth_stale`` (freshness
  outside the window: an old replay, or a clock far off), ``auth_replay``
  (freshness not above the last accepted from that source), ``auth_mac``
  (the MAC does not match: forged, spoofed or corrupted).  The MAC is checked
  before the freshness is remembered, so a forged frame cannot advance it.

**Rate limits** (:class:`RateLimit`): a token bucket per source address, on
frames that passed authentication (when it is on), so a flood from one
source — a faulty node, or an insider holding the key — cannot starve the
others; frames over it are dropped as ``rate_limited``.  After the MAC, not
before: until then the source address is only a claim, and a bucket charged
for it would let a forger use up a real vehicle's tokens.  Without
authentication a flood from many made-up addresses cannot be told from new
vehicles, and each source's bucket is full: that is what authentication is
for.  The threat model is in ``docs/security.md``.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from typing import Any

from picc.can.frames import fd_length

TICKS_PER_S = 16384


@dataclass(frozen=True)
class Security:
    """The secured-frame scheme's parameters and a platoon's key."""

    key: bytes
    mac_bytes: int = 4
    fv_bytes: int = 2
    window_s: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.key, bytes) or len(self.key) < 16:
            raise ValueError("a SecOC key is at least 16 bytes")
        if not 3 <= self.mac_bytes <= 16:
            raise ValueError(f"mac_bytes {self.mac_bytes} outside 3..16")
        if not 1 <= self.fv_bytes <= 4:
            raise ValueError(f"fv_bytes {self.fv_bytes} outside 1..4")
        cycle = (1 << (8 * self.fv_bytes)) / TICKS_PER_S
        if not 0 < self.window_s < cycle / 2:
            raise ValueError(f"window_s {self.window_s} must be in (0, {cycle / 2:g}) s "
                             f"for {self.fv_bytes} freshness bytes")

    @property
    def overhead(self) -> int:
        """Bytes a secured frame adds to its PDU (before CAN FD padding)."""
        return self.fv_bytes + self.mac_bytes


def key_for_group(secret: bytes, group: int) -> bytes:
    """A platoon's key derived from one scenario secret (HMAC-SHA256 as a KDF):
    each group (bus) has its own, so a key taken from one platoon opens no other."""
    return hmac.new(secret, b"picc secoc group %d" % group, hashlib.sha256).digest()


class Authenticator:
    """One node's SecOC state: its own freshness, and the last freshness it
    accepted from each source."""

    __slots__ = ("_cycle", "_fv_mask", "_inner", "_last", "_layout", "_mine", "_outer",
                 "_window", "sec")

    def __init__(self, sec: Security) -> None:
        self.sec = sec
        self._mine = 0
        self._last: dict[int, int] = {}
        self._fv_mask = (1 << (8 * sec.fv_bytes)) - 1
        self._cycle = self._fv_mask + 1
        self._window = round(sec.window_s * TICKS_PER_S)
        # by PDU length: see _layout_of
        self._layout: dict[int, tuple[int, int, bytes, int, int]] = {}
        # HMAC-SHA256 (RFC 2104) with the key's inner and outer blocks hashed
        # once: a MAC is then two hash copies, not a key set-up per frame
        block = sec.key if len(sec.key) <= 64 else hashlib.sha256(sec.key).digest()
        block = block.ljust(64, b"\0")
        self._inner = hashlib.sha256(bytes(b ^ 0x36 for b in block))
        self._outer = hashlib.sha256(bytes(b ^ 0x5C for b in block))

    def _mac(self, can_id: int, pdu: bytes, fresh: int) -> bytes:
        """HMAC-SHA256 over ``CAN ID || PDU || freshness``, truncated."""
        inner = self._inner.copy()
        inner.update(can_id.to_bytes(4, "big") + pdu + fresh.to_bytes(8, "big"))
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.digest()[: self.sec.mac_bytes]

    def mac_head(self, can_id: int, pdu: bytes) -> Any:
        """The MAC's inner hash with ``CAN ID || PDU`` taken in: what a frame's
        MAC at any freshness starts from (:meth:`mac_from`)."""
        inner = self._inner.copy()
        inner.update(can_id.to_bytes(4, "big") + pdu)
        return inner

    def authentic_at(self, which: list[int], heads: list[Any], macs: list[bytes],
                     fresh: int) -> list[int]:
        """Which of frames ``which`` (whose :meth:`mac_head` is ``heads[r]``)
        carry the MAC ``macs[r]`` for ``fresh``: each one's MAC (:meth:`mac_from`)."""
        fv = fresh.to_bytes(8, "big")
        outer, n, same = self._outer, self.sec.mac_bytes, hmac.compare_digest
        out = []
        for r in which:
            mac = macs[r]
            inner = heads[r].copy()
            inner.update(fv)
            o = outer.copy()
            o.update(inner.digest())
            if same(o.digest()[:n], mac):
                out.append(r)
        return out

    def mac_from(self, head: Any, fresh: int) -> bytes:
        """:meth:`_mac` at ``fresh`` of the frame whose :meth:`mac_head` is ``head``."""
        inner = head.copy()
        inner.update(fresh.to_bytes(8, "big"))
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.digest()[: self.sec.mac_bytes]

    def seal(self, can_id: int, pdu: bytes, now: float) -> bytes:
        """The secured frame's data for ``pdu`` sent at ``now``."""
        fresh = max(self._mine + 1, int(now * TICKS_PER_S))
        self._mine = fresh
        body = pdu + (fresh & self._fv_mask).to_bytes(self.sec.fv_bytes, "little") \
            + self._mac(can_id, pdu, fresh)
        return body if len(body) <= 8 else body + bytes(fd_length(len(body)) - len(body))

    def _layout_of(self, pdu_len: int) -> tuple[int, int, bytes, int, int]:
        """Where a secured frame of ``pdu_len`` PDU bytes ends its trailer, its
        length, its padding, and where its freshness and its MAC end."""
        end = pdu_len + self.sec.overhead
        size = end if end <= 8 else fd_length(end)
        fv_end = pdu_len + self.sec.fv_bytes
        layout = self._layout[pdu_len] = (end, size, bytes(size - end), fv_end,
                                          fv_end + self.sec.mac_bytes)
        return layout

    def trailer(self, data: bytes, pdu_len: int) -> tuple[int, str]:
        """``(tfv, "")``: the truncated freshness value of a secured frame of
        ``pdu_len`` PDU bytes whose length and padding are right, else ``(-1,
        reason)`` (``auth_short``, ``auth_padding``): what does not depend on time."""
        layout = self._layout.get(pdu_len)
        end, size, pad, fv_end, _ = layout if layout is not None else self._layout_of(pdu_len)
        if len(data) != size or data[end:] != pad:
            return -1, "auth_short" if len(data) < end else "auth_padding"
        return int.from_bytes(data[pdu_len:fv_end], "little"), ""

    def freshness(self, tfv: int, now: float) -> int | None:
        """The full freshness with low bits ``tfv`` nearest this receiver's clock
        at ``now``, or None outside the window (``auth_stale``)."""
        clock = int(now * TICKS_PER_S)
        cycle = self._cycle
        fresh = clock - ((clock - tfv) % cycle)
        if clock - fresh > cycle // 2:
            fresh += cycle
        # (a freshness below 0 is a time before any sender's clock started)
        return fresh if abs(fresh - clock) <= self._window and fresh >= 0 else None

    def freshness_over(self, tfv: int, first: float, last: float) -> tuple[bool, int | None]:
        """``(True, fresh)`` if :meth:`freshness` of ``tfv`` is ``fresh`` (an int,
        or None: stale) at every time in ``[first, last]``; ``(False, None)`` if
        it may change in between.  The rebuilt value moves with the clock
        and wraps once a cycle: the same value at both ends is the same
        throughout; stale at both ends is stale throughout unless the span
        could cross the whole window."""
        f0 = self.freshness(tfv, first)
        f1 = self.freshness(tfv, last)
        if f0 != f1:
            return False, None
        if f0 is None and int(last * TICKS_PER_S) - int(first * TICKS_PER_S) >= self._window:
            return False, None
        return True, f0

    def authentic(self, can_id: int, data: bytes, pdu_len: int, fresh: int) -> bool:
        """Whether the frame's MAC is the one for its ID, PDU and ``fresh``."""
        start = pdu_len + self.sec.fv_bytes
        return hmac.compare_digest(data[start:start + self.sec.mac_bytes],
                                   self._mac(can_id, data[:pdu_len], fresh))

    def verify(self, can_id: int, data: bytes, pdu_len: int, now: float) -> tuple[int, str]:
        """``(fresh, "")`` of an authentic frame whose freshness, as this
        receiver rebuilds it at ``now``, is within the window; else ``(fresh
        or -1, reason)``.  The cheap checks come first, the MAC last: the
        length and padding (:meth:`trailer`), the window (``auth_stale``),
        then the MAC (``auth_mac``).  What does not depend on the sources
        heard: the same for every receiver with this key at ``now``."""
        tfv, why = self.trailer(data, pdu_len)
        if why:
            return -1, why
        fresh = self.freshness(tfv, now)
        if fresh is None:
            return -1, "auth_stale"
        return (fresh, "") if self.authentic(can_id, data, pdu_len, fresh) else (fresh, "auth_mac")

    def accept(self, source: int, fresh: int) -> bool:
        """Remember ``fresh`` from ``source`` if it is above the last one
        accepted (an authentic frame); False: a replay."""
        if fresh <= self._last.get(source, -1):
            return False
        self._last[source] = fresh
        return True

    def open(self, can_id: int, data: bytes, pdu_len: int, source: int,
             now: float) -> tuple[bytes | None, str]:
        """``(pdu, "")`` of an authentic, fresh frame, else ``(None, reason)``."""
        fresh, why = self.verify(can_id, data, pdu_len, now)
        if why:
            return None, why
        if not self.accept(source, fresh):
            return None, "auth_replay"
        return data[:pdu_len], ""


@dataclass(frozen=True)
class RateLimit:
    """A token bucket per source: ``rate_hz`` frames a second on average,
    ``burst`` at once.  The defaults are far above what the platoon protocol
    sends (a few frames a second per vehicle, beacons 20)."""

    rate_hz: float = 200.0
    burst: float = 100.0


class Buckets:
    """Token buckets by source address, in the caller's time."""

    __slots__ = ("_b", "limit")

    def __init__(self, limit: RateLimit) -> None:
        self.limit = limit
        self._b: dict[int, tuple[float, float]] = {}

    def take(self, source: int, now: float) -> bool:
        """Whether a frame from ``source`` at ``now`` is within its rate."""
        lim = self.limit
        tokens, at = self._b.get(source, (lim.burst, now))
        tokens = min(lim.burst, tokens + max(0.0, now - at) * lim.rate_hz)
        if tokens < 1.0:
            self._b[source] = (tokens, now)
            return False
        self._b[source] = (tokens - 1.0, now)
        return True
