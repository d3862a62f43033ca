"""Attackers on a simulated V2V bus (``[[can.attacks]]`` in a scenario), to
test what authentication (``[can] security``) and rate limits protect.

An attacker is a node on one group's bus without a vehicle: it hears every
frame (a listener on the :class:`~picc.can.simbus.SimBus`), knows the
message layout (it is public: the DBC), and does not know the platoon's key.
Its frames carry made-up source addresses, so the bus counts them in
``foreign_source``.  Kinds (docs/security.md, "Attacks"):

* ``spoof_offer`` — on the first offer it hears on each stream, from A to B
  with counter *s*, ``count`` offers "from A" to B with the counters that come next
  (*s+1*, *s+2* ...), each vehicle value replaced by B itself and each
  boolean flipped, sent at once: B takes them before A's own next frames
  (which B then drops as duplicates);
* ``replay`` — every broadcast it hears, sent again byte for byte
  ``delay_s`` later;
* ``forge`` — at every step of a join (each offer, taken, ACK or broadcast
  it hears), a frame of the same kind from the same source with the next
  counter and other content (values, the offer taken, the ACK's counter);
* ``flood`` — broadcasts at ``rate_hz`` from random addresses the group does
  not use, with random values.  Against a secured bus, it sends
  :data:`FLOOD_POOL` frames and then those again, drawn at random: each is
  still a forgery (its MAC a guess, and a guess anew at each new time, since
  the freshness the receiver rebuilds is its own clock's), from the same
  made-up addresses, with the same lengths on the wire, and the simulated
  bus times a frame it has carried once (``SimNode.send_record``).  On a
  simulated bus it makes the pool when it starts (it does not listen, so
  these are the frames it would make one by one) and queues each period's
  frames in one call (``SimNode.send_set``).  Against an unsecured bus a
  repeat would be a replay its receivers may count, so every frame is new
  there.

Secured frames it makes carry the freshness it last heard plus one and a
random MAC: without the key it can do no better.  Same scenario and seed:
the same attacks.
"""

from __future__ import annotations

import bisect
import math
import random
from collections import Counter
from dataclasses import dataclass
from itertools import accumulate, repeat
from types import ModuleType
from typing import Any

import can
import numpy as np

from picc.can.frames import fd_length
from picc.can.secoc import Security
from picc.runtime.values import Value, Vid

KINDS = ("spoof_offer", "replay", "forge", "flood")
FLOOD_POOL = 1024        # a flood on a secured bus: distinct frames it makes, then repeats


@dataclass(frozen=True)
class Attack:
    """One attack of a scenario, on one group's bus, active in [start_s, stop_s)."""

    kind: str
    group: int = 0
    start_s: float = 0.0
    stop_s: float = math.inf
    rate_hz: float = 500.0        # flood
    delay_s: float = 10.0         # replay
    count: int = 16               # spoof_offer: offers per offer heard


def _altered(values: tuple[Value, ...], victim: int) -> tuple[Value, ...]:
    out: list[Value] = []
    for v in values:
        if isinstance(v, bool):
            out.append(not v)
        elif isinstance(v, Vid):
            out.append(Vid(victim))
        else:
            out.append(v)
    return tuple(out)


class Attacker:
    """The attacks of one group, on its bus."""

    def __init__(self, bus: Any, codec: ModuleType, attacks: list[Attack],
                 security: Security | None, used: set[int], seed: int) -> None:
        self.bus = bus
        self.codec = codec
        self.attacks = attacks
        self.sec = security
        self.node = bus.channel(None, receive=False)   # it hears through a listener
        self.rng = random.Random(seed)
        self.injected: dict[str, int] = {k: 0 for k in KINDS if any(a.kind == k for a in attacks)}
        self._pdu_len = {base >> 16 & 0xFF: n for base, n, _ in codec.MESSAGES.values()}
        self._bcast_arity = sorted(int(name.rsplit("_", 1)[1]) for name in codec.MESSAGES
                                   if name.startswith("PI_BCAST_"))
        self._fake = [a for a in range(1, 254) if a not in used] or [253]
        self._fake_vids = [Vid(a) for a in self._fake]
        self._mine: Counter[tuple[int, bytes]] = Counter()     # sent, not yet heard back
        self._spoofed: set[tuple[int, int]] = set()
        self._pending: list[tuple[float, can.Message, str]] = []
        self._last_fv = 0
        self._flood_next: dict[int, float] = {}
        self._flood_pool: list[Any] = []     # frame records (a secured bus: see FLOOD_POOL)
        self._flood_set: Any = None          # the pool as the bus's frame set, once full
        self._flood_draw: np.random.Generator | None = None   # which record to repeat
        self._flood_block: tuple[list[int], int] = ([], 0)     # drawn, the next to take
        self._listening = any(a.kind != "flood" for a in attacks)   # a flood needs not listen
        self._floods = [a for a in attacks if a.kind == "flood"] if self._bcast_arity else []
        # straight onto a simulated bus (unless it also listens, to tell its own
        # frames from what it hears); repeats where the bus is secured
        self._direct = not self._listening and hasattr(self.node, "send_frame")
        self._pooled = self._direct and security is not None and hasattr(self.node, "send_record")
        self._bulk = self._pooled and hasattr(self.node, "send_set")
        if self._listening:
            bus.add_listener(self._hear)

    # ------------------------------------------------------------ frames
    def _data(self, pdu: bytes) -> bytes:
        if self.sec is None:
            return pdu
        fv = (self._last_fv + 1) & ((1 << (8 * self.sec.fv_bytes)) - 1)
        data = pdu + fv.to_bytes(self.sec.fv_bytes, "little") \
            + self.rng.getrandbits(8 * self.sec.mac_bytes).to_bytes(self.sec.mac_bytes, "little")
        return data if len(data) <= 8 else data + bytes(fd_length(len(data)) - len(data))

    def _frame(self, can_id: int, pdu: bytes, at: float) -> can.Message:
        data = self._data(pdu)
        return can.Message(timestamp=at, arbitration_id=can_id, data=data, is_fd=len(data) > 8,
                           bitrate_switch=len(data) > 8)

    def _send(self, msg: can.Message, kind: str) -> None:
        key = (msg.arbitration_id, bytes(msg.data))
        try:
            self.node.send(msg)
        except can.CanError:
            return
        self._mine[key] += 1
        self.injected[kind] += 1

    def _send_fast(self, can_id: int, data: bytes, at: float, kind: str) -> None:
        """:meth:`_send` of a frame's whole ``data`` (secured: with its trailer;
        padded here to a CAN FD length) without a ``can.Message`` where the
        node takes frames directly."""
        if len(data) > 8:
            data += bytes(fd_length(len(data)) - len(data))
        fd = len(data) > 8
        send_frame = getattr(self.node, "send_frame", None)
        if send_frame is None:
            self._send(can.Message(timestamp=at, arbitration_id=can_id, data=data, is_fd=fd,
                                   bitrate_switch=fd), kind)
            return
        send_frame(can_id, data, at, fd, fd)
        if self._listening:
            self._mine[(can_id, data)] += 1
        self.injected[kind] += 1

    def _active(self, kind: str, t: float) -> list[Attack]:
        return [a for a in self.attacks if a.kind == kind and a.start_s <= t < a.stop_s]

    # ------------------------------------------------------------ hearing
    def _hear(self, msg: can.Message) -> None:
        data = bytes(msg.data)
        key = (msg.arbitration_id, data)
        if self._mine[key] > 0:
            self._mine[key] -= 1
            return
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            return
        can_id = msg.arbitration_id
        n = self._pdu_len.get(can_id >> 16 & 0xFF)
        if n is None or len(data) < n:
            return
        pdu = data[:n]
        if self.sec is not None and len(data) >= n + self.sec.fv_bytes:
            self._last_fv = int.from_bytes(data[n:n + self.sec.fv_bytes], "little")
        try:
            kind, sa, da, seq, payload = self.codec.decode_frame(can_id, pdu)
        except self.codec.DecodeError:
            return
        t = msg.timestamp + 1e-4            # it answers at once
        for a in self._active("replay", t):
            if kind == "bcast":
                copy = can.Message(timestamp=t + a.delay_s, arbitration_id=can_id, data=data,
                                   is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch)
                self._pending.append((t + a.delay_s, copy, "replay"))
        for a in self._active("spoof_offer", t):
            if kind == "offer" and (sa, da) not in self._spoofed:
                self._spoofed.add((sa, da))
                chan, values = payload
                for i in range(a.count):
                    fid, fpdu = self.codec.encode_offer(sa, da, (seq + 1 + i) & 0xF, chan,
                                                        _altered(values, da))
                    self._send(self._frame(fid, fpdu, t), "spoof_offer")
        if self._active("forge", t):
            forged = self._forge(kind, sa, da, seq, payload)
            if forged is not None:
                self._send(self._frame(*forged, t), "forge")

    def _forge(self, kind: str, sa: int, da: int, seq: int,
               payload: Any) -> tuple[int, bytes] | None:
        nxt = (seq + 1) & 0xF
        c = self.codec
        if kind == "offer":
            chan, values = payload
            return c.encode_offer(sa, da, nxt, chan, _altered(values, da))  # type: ignore[no-any-return]
        if kind == "taken":
            return c.encode_taken(sa, da, nxt, (int(payload) + 1) & 0xFFFF)  # type: ignore[no-any-return]
        if kind == "ack":
            return c.encode_ack(sa, da, nxt)  # type: ignore[no-any-return]
        if kind == "bcast":
            return c.encode_bcast(sa, nxt, _altered(payload, sa))  # type: ignore[no-any-return]
        return None

    # ------------------------------------------------------------ time
    def step(self, t0: float, t1: float) -> None:
        """Send what is due in ``[t0, t1)``: replays, and the flood's frames."""
        if self._pending:
            due = [p for p in self._pending if p[0] < t1]
            if due:
                self._pending = [p for p in self._pending if p[0] >= t1]
                for _, msg, kind in due:
                    self._send(msg, kind)
        for a in self._floods:
            if a.start_s <= t0 < a.stop_s:
                self._flood(a, t0, t1)

    def _flood(self, a: Attack, t0: float, t1: float) -> None:
        """The flood's broadcasts in ``[t0, t1)``: made-up source and vehicle
        values, a random counter and (secured) the last freshness heard plus
        one and a random MAC: all from one random draw per frame; on a secured
        bus, :data:`FLOOD_POOL` frames in the order made, then those again, one
        drawn at random each time."""
        period = 1.0 / a.rate_hz
        at = self._flood_next.get(id(a), max(t0, a.start_s))
        stop = min(t1, a.stop_s)
        node = self.node
        sent = 0
        if self._bulk:
            # on a simulated bus: the period's frames in one call, at the times
            # the loops below make (cumsum adds in order), the pool's frames
            # in the order they were made, then repeats drawn at random
            if at < stop:
                if self._flood_set is None:
                    self._fill_pool()
                # at, at + period, ... as the loops below add them (accumulate adds in order)
                times = list(accumulate(repeat(period, math.ceil((stop - at) / period) + 1),
                                        initial=at))
                while times[-1] < stop:
                    times.append(times[-1] + period)
                sent = bisect.bisect_left(times, stop)
                at = times[sent]
                node.send_set(self._flood_set, self._draws(sent), times[:sent])
        elif self._pooled:
            pool, send = self._flood_pool, node.send_record
            while at < stop and len(pool) < FLOOD_POOL:
                fid, data = self._flood_frame()
                pool.append(node.frame(fid, data, len(data) > 8, len(data) > 8))
                send(pool[-1], at)
                sent += 1
                at += period
            draw, pick = self.rng.getrandbits, FLOOD_POOL.bit_length() - 1
            while at < stop:
                send(pool[draw(pick)], at)
                sent += 1
                at += period
        elif self._direct:
            make, send_frame = self._flood_frame, node.send_frame
            while at < stop:
                fid, data = make()
                fd = len(data) > 8
                send_frame(fid, data, at, fd, fd)     # it pads a CAN FD frame
                sent += 1
                at += period
        else:
            while at < stop:
                fid, data = self._flood_frame()
                self._send_fast(fid, data, at, "flood")
                at += period
        self.injected["flood"] += sent
        self._flood_next[id(a)] = at

    def _fill_pool(self) -> None:
        """The flood's :data:`FLOOD_POOL` frames, made at once when it starts
        (the frames it would make one by one: it does not listen, so nothing
        it hears in between changes them), as the bus's frame set."""
        node = self.node
        for _ in range(FLOOD_POOL):
            fid, data = self._flood_frame()
            self._flood_pool.append(node.frame(fid, data, len(data) > 8, len(data) > 8))
        self._flood_set = node.frame_set(self._flood_pool)
        self._flood_draw = np.random.default_rng(self.rng.getrandbits(64))
        self._flood_block = (list(range(FLOOD_POOL)), 0)

    def _draws(self, n: int) -> list[int]:
        """The next ``n`` records of the pool to repeat, drawn at random (in
        blocks: a slice of the block is all a period takes)."""
        block, at = self._flood_block
        if at + n > len(block):
            block = block[at:] + self._flood_draw.integers(  # type: ignore[union-attr]
                0, FLOOD_POOL, max(4096, n)).tolist()
            at = 0
        self._flood_block = (block, at + n)
        return block[at:at + n]

    def _flood_frame(self) -> tuple[int, bytes]:
        """One flood broadcast ``(ID, data)`` from one random draw (secured: the
        freshness last heard plus one and a random MAC, unpadded)."""
        n = self._bcast_arity[0]
        vids, k = self._fake_vids, len(self._fake_vids)
        sec = self.sec
        mac_bytes = sec.mac_bytes if sec is not None else 0
        r = self.rng.getrandbits(16 * (n + 1) + 4 + 8 * mac_bytes)
        values = (vids[(r & 0xFFFF) % k],) if n == 1 else \
            tuple(vids[(r >> 16 * i & 0xFFFF) % k] for i in range(n))
        r >>= 16 * n
        fid, pdu = self.codec.encode_bcast(vids[(r & 0xFFFF) % k].addr, r >> 16 & 0xF, values)
        if sec is None:
            return fid, pdu
        fv = (self._last_fv + 1) & ((1 << (8 * sec.fv_bytes)) - 1)
        return fid, pdu + fv.to_bytes(sec.fv_bytes, "little") \
            + (r >> 20).to_bytes(mac_bytes, "little")
