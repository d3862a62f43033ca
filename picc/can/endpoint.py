"""The runtime's :class:`~picc.runtime.transport.Endpoint` over any python-can
bus (``virtual``, ``socketcan``/``vcan``, :mod:`picc.can.simbus`...), with the
reliability the semantics asks for (docs/can.md, "Reliability").

Per ordered pair of vehicles (*me* → *peer*) there is one **stream** of
reliable frames, offers and takens, numbered 0, 1, 2...; the frame carries the
number mod 16 (``SEQ``).  The stream is stop-and-wait: one frame in flight, the
next only once ``PI_ACK`` came back.  A frame not acknowledged within the
retransmission timeout is sent again, the timeout doubling from
``rto_s`` up to ``max_rto_s``; after ``give_up_s`` without an ACK the endpoint
gives up on that message: it comes back from :meth:`CanEndpoint.failed` (the
runtime counts it as *undeliverable*; the offering thread stays blocked, as a
π output with no receiver does) and the stream goes on with the next one.
The receiver delivers a frame if its number is the next one expected from
that peer, or up to seven ahead of it (the sender gave up on the frames
between: the receiver counts them in ``skipped`` and resynchronises), and
acknowledges every copy: a frame up to eight behind is a duplicate,
acknowledged and dropped.  So loss delays a message, or after ``give_up_s``
loses it, but never duplicates or reorders it, and a peer that was out of
reach for a while is reached again when it is back.

Broadcasts are not acknowledged (at most once): a 4-bit counter lets the
receiver drop a copy it already took from that sender within ``dup_window_s``.

Frames that cannot be decoded — unknown identifier, wrong length, bad CRC,
malformed field, a frame claiming this vehicle's own source address, a beacon
for a vehicle whose two halves disagree — are counted in :attr:`CanEndpoint.stats`
and dropped; nothing a peer sends can raise out of :meth:`CanEndpoint.poll`.

With ``security`` (:class:`picc.can.secoc.Security`) every frame is sent
secured — its payload followed by a truncated freshness value and a truncated
MAC, after AUTOSAR SecOC — and a frame that is not authentic and fresh is
dropped and counted (``auth_mac``, ``auth_replay``, ``auth_stale``...) before
anything else looks at it.  A token bucket per source (``rate_limit``,
:class:`picc.can.secoc.RateLimit`) drops frames over its rate
(``rate_limited``).  Without security, what the counters can tell is still
counted: ``conflicts`` (a repeated reliable frame whose bytes differ from
those delivered under its number from that peer, among the last 16: a
retransmission repeats its bytes, so someone else sent one of the two) and ``bcast_repeats`` (a
broadcast identical to one taken from that source before its duplicate
window: a replay, or a sender repeating itself exactly).

Time is whatever ``now`` the caller passes: simulated time over
:mod:`picc.can.simbus`, ``time.monotonic()`` over a real bus; the endpoint
never reads a clock or starts a thread (python-can's ``Notifier`` and
``send_periodic`` run on wall-clock time, ``docs/sources.md``).
"""

from __future__ import annotations

import hmac
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, NamedTuple

import can

from picc.can.secoc import Authenticator, Buckets, RateLimit, Security
from picc.runtime.transport import Broadcast, Message, Offer, Taken, Withdraw
from picc.runtime.values import Value


@dataclass(frozen=True, slots=True)
class Reliability:
    """Retransmission and give-up times [s]."""

    rto_s: float = 0.25           # first retransmission timeout (> the round trip)
    max_rto_s: float = 1.0        # backoff bound
    give_up_s: float = 5.0        # no ACK for this long: that message is given up on
    dup_window_s: float = 1.0     # broadcasts: a counter seen this recently is a duplicate


class Beacon(NamedTuple):
    """A vehicle's position/state beacon, as decoded (both halves)."""

    address: int
    time_ms: int                  # generation time mod 65536 ms
    received_s: float
    x_m: float
    y_m: float
    heading_deg: float
    speed_mps: float
    accel_mps2: float
    length_m: float
    lane: int
    role: str | None


DEFAULT_RATE_LIMIT = RateLimit()
# one object per (codec, security) in use: what receivers sharing a frame's
# decoding compare, by identity
_MEMO_KEYS: dict[tuple[ModuleType, Security], tuple[ModuleType, Security]] = {}


@dataclass
class EndpointStats:
    """Counts for the run's report."""

    frames_sent: int = 0
    frames_received: int = 0
    retransmissions: int = 0
    duplicates: int = 0           # reliable frames received again (acknowledged, dropped)
    bcast_duplicates: int = 0
    acks_sent: int = 0
    delivered: int = 0            # π messages handed to the runtime
    failed: int = 0               # π messages given up on
    skipped: int = 0              # frames a peer gave up on, stepped over on resynchronising
    beacons: int = 0
    not_for_me: int = 0           # addressed to another vehicle (normal on a shared medium)
    send_errors: int = 0          # the bus refused a frame (counted as lost)
    unencodable: int = 0          # a message the catalogue cannot carry (reported failed)
    conflicts: int = 0            # a reliable frame's number again, with other bytes
    bcast_repeats: int = 0        # a broadcast's exact bytes again after its duplicate window
    dropped: Counter[str] = field(default_factory=Counter)   # bad input, by reason

    def as_dict(self) -> dict[str, object]:
        d = {k: v for k, v in self.__dict__.items() if k != "dropped"}
        d["dropped"] = dict(sorted(self.dropped.items()))
        return d


class _InFlight:
    __slots__ = ("attempts", "can_id", "data", "first", "index", "last", "message", "rto")

    def __init__(self, index: int, message: Offer | Taken | Withdraw, can_id: int, data: bytes,
                 now: float, rto: float) -> None:
        self.index = index
        self.message = message
        self.can_id = can_id
        self.data = data
        self.first = now
        self.last = now
        self.rto = rto
        self.attempts = 1


class _Out:
    """My stream to one peer."""

    __slots__ = ("inflight", "next_index", "queue")

    def __init__(self) -> None:
        self.next_index = 0
        self.queue: deque[tuple[int, Offer | Taken | Withdraw]] = deque()
        self.inflight: _InFlight | None = None


# reasons a secured frame is refused before its freshness is judged: they do
# not depend on when it arrives (a decoding error comes after the MAC, which does)
_TIMELESS = frozenset({"error_frame", "remote_frame", "standard_id", "unknown_id",
                       "auth_short", "auth_padding"})


class _SetMemo:
    """What an endpoint's check keeps per record of a frame set queued in bulk
    (``CanEndpoint._check_many``): ``tfvs`` the truncated freshness each
    carries (-1: its fate does not depend on time, ``fixed`` holds it as an
    index into ``reasons``, 0: it passes), ``timed`` how many carry one,
    ``uniform`` the one they all carry (else None); ``code`` the reason each
    is refused at the freshness ``fresh`` it was last judged at (``other``:
    the records judged at all and not found forged); ``head`` its
    MAC's hash with all but the freshness taken in
    (:meth:`Authenticator.mac_head`), ``mac`` the MAC it carries."""

    __slots__ = ("code", "fixed", "fresh", "head", "mac", "other", "reasons", "tfvs", "timed",
                 "uniform")

    def __init__(self, ep: CanEndpoint, frames: Sequence[Any]) -> None:
        self.reasons: list[str | None] = [None, "auth_stale"]
        self.tfvs: list[int] = []
        self.fixed: list[int] = []
        for frame in frames:
            got = ep._timeless(frame, 0.0)
            if got.__class__ is tuple:
                self.tfvs.append(-1)
                self.fixed.append(self.code_of(got[2]))  # type: ignore[index]
            else:
                self.tfvs.append(got)  # type: ignore[arg-type]
                self.fixed.append(0)
        tfvs = self.tfvs
        self.timed = sum(1 for x in tfvs if x >= 0)
        self.uniform = tfvs[0] if tfvs and tfvs[0] >= 0 and len(set(tfvs)) == 1 else None
        self.code = [0] * len(tfvs)
        self.fresh = [-1] * len(tfvs)          # none judged yet (a freshness is >= 0)
        self.other: set[int] = set()           # judged and not refused as forged
        self.head: list[Any] = []
        self.mac: list[bytes] = []
        auth = ep._auth
        for frame, x in zip(frames, tfvs):
            if x < 0 or auth is None:
                self.head.append(None)
                self.mac.append(b"")
                continue
            n = ep._pdu_len[frame.can_id >> 16 & 0xFF]
            self.head.append(auth.mac_head(frame.can_id, frame.data[:n]))
            self.mac.append(frame.data[n + auth.sec.fv_bytes:n + auth.sec.overhead])

    def code_of(self, reason: str | None) -> int:
        if reason is None:
            return 0
        try:
            return self.reasons.index(reason)
        except ValueError:
            self.reasons.append(reason)
            return len(self.reasons) - 1

    def tally(self, idx: Sequence[int], codes: list[int]) -> tuple[dict[str, int], list[int]]:
        """``({reason: count}, positions that pass)`` of the frames whose reason
        codes are ``codes[idx[i]]``."""
        n = Counter(map(codes.__getitem__, idx))
        passed = [p for p, r in enumerate(idx) if codes[r] == 0] if n[0] else []
        return {self.reasons[c]: k for c, k in n.items() if c}, passed  # type: ignore[misc]


class CanEndpoint:
    """One vehicle's π transport on a python-can bus.

    ``codec`` is the spec's generated ``can_interface`` module (or
    :func:`picc.can.codegen.load_interface` of the program).
    """

    def __init__(self, bus: can.BusABC, address: int, codec: ModuleType,
                 reliability: Reliability | None = None, *, log: object | None = None,
                 security: Security | None = None,
                 rate_limit: RateLimit | None = DEFAULT_RATE_LIMIT) -> None:
        if not 0 <= address < 254:
            raise ValueError(f"vehicle address {address} outside 0..253")
        self.bus = bus
        self.address = address
        self.codec = codec
        self.reliability = reliability or Reliability()
        self._stats = EndpointStats()
        self.log = log       # called with every frame sent and received (e.g. a RunLog)
        self._out: dict[int, _Out] = {}
        # peers whose stream has a frame in flight or queued (what poll pumps)
        self._busy: set[int] = set()
        self._expect: dict[int, int] = {}  # peer -> next stream index expected from it
        # offers I made still waiting for Taken: (peer, index mod 65536) -> runtime seq
        self._pending: dict[tuple[int, int], int] = {}
        # offers I withdrew, oldest first, so that a Taken that crossed the
        # Withdraw still reaches the runtime (which counts it as late)
        self._withdrawn: dict[tuple[int, int], int] = {}
        self._bcast_seq = 0
        self._bcast_seen: dict[int, deque[tuple[int, float]]] = {}
        self._failed: list[Offer | Taken | Withdraw] = []
        self._inbox: list[Message] = []
        self._halves: dict[int, tuple[int, tuple[float, ...]]] = {}
        self._beacons: dict[int, Beacon] = {}
        # a picc.can.simbus node: frames without python-can messages, decoded
        # once per bus (python-can filters set on the node: the ordinary path)
        self._sim = hasattr(bus, "take_frames")
        self._send_frame = getattr(bus, "send_frame", None)
        self.security = security
        self._auth = Authenticator(security) if security is not None else None
        self._buckets = Buckets(rate_limit) if rate_limit is not None else None
        # PF -> the authentic PDU's length, to find the SecOC trailer
        self._pdu_len = {base >> 16 & 0xFF: n for base, n, _ in codec.MESSAGES.values()}
        # what a decoding shared by the receivers of a frame depends on
        self._memo_key: object = codec if security is None else _MEMO_KEYS.setdefault(
            (codec, security), (codec, security))
        self._last_rx: dict[int, dict[int, bytes]] = {}     # peer -> SEQ -> bytes delivered
        self._bcast_bytes: dict[int, dict[bytes, float]] = {}  # source -> frame -> last seen
        # a simulated bus checks each frame once on delivery for all the nodes
        # that share this check, and counts the frames it refuses for them
        # without handing them over (a flood of forgeries costs one check per
        # frame); they are folded into ``stats`` when it is read
        screen = getattr(bus, "set_screen", None)
        self._fold = None
        if screen is not None and log is None and not bus.filters:
            self._fold = screen(self._memo_key, self._check_shared, self._stats,
                                self._check_many)

    @property
    def stats(self) -> EndpointStats:
        """The counts so far (with the frames a simulated bus refused for this node)."""
        if self._fold is not None:
            self._fold()
        return self._stats

    # ---------------------------------------------------------------- send
    def send(self, message: Message, now: float) -> None:
        """Queue a π message; offers and takens travel reliably, broadcasts once."""
        if isinstance(message, Broadcast):
            try:
                can_id, data = self.codec.encode_bcast(self.address, self._bcast_seq,
                                                       message.values)
            except (ValueError, TypeError):
                self._stats.unencodable += 1          # lost, as a broadcast may be
                return
            self._bcast_seq = (self._bcast_seq + 1) & 0xF
            self._transmit(can_id, data, now)
            return
        peer = message.dst
        out = self._out.get(peer)
        if out is None:
            out = self._out[peer] = _Out()
        if isinstance(message, Offer):
            # check it encodes before it takes a stream number (a channel serial
            # over 65535, an arity the catalogue lacks): else it would block the stream
            try:
                self.codec.encode_offer(self.address, peer, 0, message.chan, message.values)
            except (ValueError, TypeError):
                self._stats.unencodable += 1
                self._fail(message)
                return
        if isinstance(message, Withdraw):
            key = next((k for k, v in self._pending.items()
                        if k[0] == peer and v == message.seq), None)
            if key is None:
                return                  # the offer never went out (or failed): nothing to undo
            self._withdrawn[key] = self._pending.pop(key)
            if len(self._withdrawn) > 1024:
                del self._withdrawn[next(iter(self._withdrawn))]
            message = Withdraw(message.src, peer, key[1])
        index = out.next_index
        out.next_index += 1
        if isinstance(message, Offer):
            self._pending[(peer, index & 0xFFFF)] = message.seq
        out.queue.append((index, message))
        self._pump_stream(peer, out, now)

    def send_beacon(self, now: float, x_m: float, y_m: float, heading_deg: float,
                    speed_mps: float, accel_mps2: float, length_m: float, lane: int,
                    role: str | None) -> None:
        """Broadcast this vehicle's beacon (two frames) stamped ``now``."""
        for can_id, data in self.codec.encode_beacon(self.address, now, x_m, y_m, heading_deg,
                                                     speed_mps, accel_mps2, length_m, lane,
                                                     role):
            self._transmit(can_id, data, now)

    def _transmit(self, can_id: int, data: bytes, now: float) -> None:
        if self._auth is not None:
            try:
                data = self._auth.seal(can_id, data, now)
            except ValueError:          # PDU, freshness and MAC over 64 bytes: not sent
                self._stats.unencodable += 1
                return
        fd = len(data) > 8
        if self._send_frame is not None and self.log is None:
            try:
                self._send_frame(can_id, data, now, fd, fd)
            except (can.CanError, ValueError, OSError):
                self._stats.send_errors += 1
                return
            self._stats.frames_sent += 1
            return
        msg = can.Message(timestamp=now, arbitration_id=can_id, is_extended_id=True,
                          data=data, is_fd=fd, bitrate_switch=fd)
        try:
            self.bus.send(msg)
        except (can.CanError, ValueError, OSError):
            self._stats.send_errors += 1
            return
        self._stats.frames_sent += 1
        if self.log is not None:
            self.log(msg)  # type: ignore[operator]

    def _pump_stream(self, peer: int, out: _Out, now: float) -> None:
        self._pump(peer, out, now)
        if out.inflight is None and not out.queue:
            self._busy.discard(peer)
        else:
            self._busy.add(peer)

    def _pump(self, peer: int, out: _Out, now: float) -> None:
        rel = self.reliability
        fl = out.inflight
        if fl is not None:
            if now - fl.first >= rel.give_up_s:
                # the peer did not acknowledge it in time: give this message
                # up, and go on with the next (the peer resynchronises on it)
                out.inflight = None
                self._fail(fl.message)
                self._pump(peer, out, now)
                return
            if now - fl.last < fl.rto:
                return
            fl.last = now
            fl.attempts += 1
            fl.rto = min(fl.rto * 2.0, rel.max_rto_s)
            self._stats.retransmissions += 1
            self._transmit(fl.can_id, fl.data, now)
            return
        if not out.queue:
            return
        index, m = out.queue.popleft()
        if isinstance(m, Offer):
            can_id, data = self.codec.encode_offer(self.address, peer, index, m.chan, m.values)
        elif isinstance(m, Withdraw):
            can_id, data = self.codec.encode_withdraw(self.address, peer, index, m.seq)
        else:
            can_id, data = self.codec.encode_taken(self.address, peer, index, m.seq)
        out.inflight = _InFlight(index, m, can_id, data, now, rel.rto_s)
        self._transmit(can_id, data, now)

    def _fail(self, m: Offer | Taken | Withdraw) -> None:
        if isinstance(m, Offer):
            self._pending = {k: v for k, v in self._pending.items()
                             if not (k[0] == m.dst and v == m.seq)}
        self._stats.failed += 1
        self._failed.append(m)

    # ---------------------------------------------------------------- poll
    def poll(self, now: float) -> Sequence[Message]:
        """Take in every frame the bus has, acknowledge, retransmit what is due,
        and return the π messages delivered since the last poll, in order."""
        bus = self.bus
        if self._sim and bus.unfiltered:  # type: ignore[attr-defined]
            # a simulated bus: its shared frames, all of them (nothing is
            # left for recv); a frame bad in any way is counted and dropped
            for t, frame in bus.take_frames():  # type: ignore[attr-defined]
                self._receive_frame(frame, t, now)
        else:
            recv = self.bus.recv
            while True:
                try:
                    msg = recv(0.0)
                except (can.CanError, OSError, ValueError):
                    self._stats.dropped["bus_error"] += 1
                    break
                if msg is None:
                    break
                self._receive(msg, now)
        if self._busy:                  # in the order the streams began, as ever
            for peer, out in self._out.items():
                if out.inflight is not None or out.queue:
                    self._pump_stream(peer, out, now)
        if not self._inbox:
            return ()
        got, self._inbox = self._inbox, []
        self._stats.delivered += len(got)
        return got

    def quiet(self) -> bool:
        """Whether a :meth:`poll` now would do nothing, and would go on doing
        nothing until a frame arrives at the node (``bus.has_frames()``): on a
        simulated bus, no frame waiting, no stream with a message in flight or
        queued (nothing to retransmit or give up), nothing delivered or failed
        and not yet handed out.  Always False on another bus."""
        bus = self.bus
        return (self._sim and bus.unfiltered and not self._busy  # type: ignore[attr-defined]
                and not self._inbox and not self._failed
                and not bus.has_frames())  # type: ignore[attr-defined]

    def failed(self) -> Sequence[Offer | Taken | Withdraw]:
        """Messages given up on since the last call (no ACK within ``give_up_s``)."""
        if not self._failed:
            return ()
        out, self._failed = self._failed, []
        return out

    def beacons(self) -> dict[int, Beacon]:
        """The latest complete beacon from each vehicle heard."""
        return dict(self._beacons)

    def _receive(self, msg: can.Message, now: float) -> None:
        self._stats.frames_received += 1
        if self.log is not None:
            self.log(msg)  # type: ignore[operator]
        dropped = self._stats.dropped
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            dropped["error_frame" if msg.is_error_frame else "remote_frame"
                    if msg.is_remote_frame else "standard_id"] += 1
            return
        can_id = msg.arbitration_id
        data = bytes(msg.data)
        fresh = -1
        if self._auth is not None:
            n = self._pdu_len.get(can_id >> 16 & 0xFF)
            if n is None:
                dropped["unknown_id"] += 1
                return
            fresh, why = self._auth.verify(can_id, data, n, now)
            if why:
                dropped[why] += 1
                return
            data = data[:n]
        try:
            decoded = self.codec.decode_frame(can_id, data)
        except self.codec.DecodeError as e:
            dropped[e.reason] += 1
            return
        if self._admit(can_id, fresh, now):
            self._take_in(decoded, now, can_id, data)

    def _admit(self, can_id: int, fresh: int, now: float) -> bool:
        """An authentic frame (or any, without security): fresh (above the last
        freshness from its source) and within its source's rate."""
        source = can_id & 0xFF
        if self._auth is not None and not self._auth.accept(source, fresh):
            self._stats.dropped["auth_replay"] += 1
            return False
        if self._buckets is not None and not self._buckets.take(source, now):
            self._stats.dropped["rate_limited"] += 1
            return False
        return True

    def _receive_frame(self, frame: Any, t: float, now: float) -> None:
        """:meth:`_receive` of a simulated bus's shared frame (arrived at ``t``),
        checked and decoded once for every receiver sharing this check."""
        self._stats.frames_received += 1
        if self.log is not None:
            node = self.bus
            self.log(frame.message(t, node.simbus.name,  # type: ignore[operator, attr-defined]
                                   frame.sender is not node))
        memo = frame.decoded
        if memo is None or memo[0] is not self._memo_key or memo[5] != t:
            memo = frame.decoded = self._check_shared(frame, t)
        if memo[2] is not None:
            self._stats.dropped[memo[2]] += 1
        elif self._admit(frame.can_id, memo[3], now):
            self._take_in(memo[1], now, frame.can_id, memo[4])

    def _check_shared(self, frame: Any, t: float) -> tuple[Any, ...]:
        """``(key, decoded, reason, freshness, PDU, t, tfv)`` of a simulated
        bus's frame arriving at ``t``: what does not depend on the receiver's
        own state (flags, length and padding, freshness window, MAC, decoding),
        the same for every receiver with this codec and key (``reason``: why
        it is refused, else None; ``tfv``: the truncated freshness it carries,
        -1 if none).  Freshness is judged at the arrival time.  A frame checked
        before with this key (a record queued again, a delayed copy: the same
        bytes) keeps what does not depend on time, and its MAC and decoding
        while its freshness at ``t`` is the same."""
        key = self._memo_key
        auth = self._auth
        memo = frame.decoded
        if memo is not None and memo[0] is key:
            why = memo[2]
            if auth is None or why in _TIMELESS:
                return memo[:5] + (t, memo[6])
            fresh = auth.freshness(memo[6], t)
            if fresh is None:
                return (key, None, "auth_stale", -1, frame.data, t, memo[6])
            if fresh == memo[3] and why != "auth_stale":
                return memo[:5] + (t, memo[6])
            return self._authentic(frame, t, fresh, memo[6])
        got = self._timeless(frame, t)
        if got.__class__ is tuple:
            return got  # type: ignore[return-value]
        fresh = auth.freshness(got, t)  # type: ignore[union-attr, arg-type]
        if fresh is None:
            return (key, None, "auth_stale", -1, frame.data, t, got)
        return self._authentic(frame, t, fresh, got)  # type: ignore[arg-type]

    def _timeless(self, frame: Any, t: float) -> tuple[Any, ...] | int:
        """:meth:`_check_shared`'s memo of a frame whose fate does not depend on
        when it arrives (flags, identifier, length and padding; without
        security, all of it), else the truncated freshness it carries."""
        key = self._memo_key
        if frame.error or frame.remote or not frame.ext:
            return (key, None, "error_frame" if frame.error else "remote_frame"
                    if frame.remote else "standard_id", -1, b"", t, -1)
        can_id, data = frame.can_id, frame.data
        auth = self._auth
        if auth is None:
            return self._decoded(can_id, data, t, -1, -1)
        n = self._pdu_len.get(can_id >> 16 & 0xFF)
        if n is None:
            return (key, None, "unknown_id", -1, data, t, -1)
        tfv, why = auth.trailer(data, n)
        if why:
            return (key, None, why, -1, data, t, -1)
        return tfv

    def _check_many(self, fset: Any, idx: list[int], t: list[float]
                    ) -> tuple[dict[str, int], list[int]]:
        """:meth:`_check_shared` of records ``fset.frames[idx[i]]`` arriving at
        ``t[i]`` (a simulated bus's frames queued in bulk, ``SimNode.set_screen``;
        ``t`` not falling): ``({reason: frames refused}, positions of those that
        pass)``.  Each frame's freshness is the one rebuilt at its own arrival:
        where the records carry one truncated freshness and it rebuilds to the
        same at the first and the last arrival, that for all
        (:meth:`Authenticator.freshness_over`), else frame by frame; a record's
        MAC and decoding are kept, in ``fset.memo``, for the freshness they
        were judged at, as :meth:`_check_shared` keeps them on the frame."""
        memo = fset.memo.get(self._memo_key)
        if memo is None:
            memo = fset.memo[self._memo_key] = _SetMemo(self, fset.frames)
        auth = self._auth
        if auth is None or not memo.timed:             # every record's fate is timeless
            return memo.tally(idx, memo.fixed)
        code = memo.code
        if memo.uniform is not None:
            same, fresh = auth.freshness_over(memo.uniform, t[0], t[-1])
            if same:
                if fresh is None:
                    return {"auth_stale": len(idx)}, []
                at = memo.fresh
                rs = set(idx)
                need = [r for r in rs if at[r] != fresh]
                if need:
                    # the records not judged at this freshness, each once: their
                    # MACs at once (a third of the flood's frames come here)
                    ok = auth.authentic_at(need, memo.head, memo.mac, fresh)
                    forged = memo.code_of("auth_mac")
                    for r in need:
                        code[r] = forged
                        at[r] = fresh
                    memo.other.difference_update(need)
                    for r in ok:                                # authentic: decoded
                        self._judge(fset, memo, r, fresh, t[0])
                if memo.other.isdisjoint(rs):                   # all judged forged at fresh
                    return {"auth_mac": len(idx)}, []
                return memo.tally(idx, code)
        # frame by frame
        codes = []
        tfvs, fixed, at = memo.tfvs, memo.fixed, memo.fresh
        for r, when in zip(idx, t):
            if tfvs[r] < 0:
                codes.append(fixed[r])
                continue
            f = auth.freshness(tfvs[r], when)
            if f is None:
                codes.append(1)                         # auth_stale
                continue
            if at[r] != f:
                self._judge(fset, memo, r, f, when)
            codes.append(code[r])
        return memo.tally(range(len(codes)), codes)

    def _judge(self, fset: Any, memo: _SetMemo, r: int, fresh: int, t: float) -> None:
        """Record ``r``'s MAC at ``fresh`` (and, if it holds, its decoding), kept."""
        if not hmac.compare_digest(memo.mac[r], self._auth.mac_from(  # type: ignore[union-attr]
                memo.head[r], fresh)):
            memo.code[r] = memo.code_of("auth_mac")
        else:
            memo.code[r] = memo.code_of(self._authentic(fset.frames[r], t, fresh,
                                                        memo.tfvs[r])[2])
        memo.fresh[r] = fresh
        if memo.code[r] == memo.code_of("auth_mac"):
            memo.other.discard(r)
        else:
            memo.other.add(r)

    def _authentic(self, frame: Any, t: float, fresh: int, tfv: int) -> tuple[Any, ...]:
        """:meth:`_check_shared` of a secured frame fresh at ``t``: its MAC, then its PDU decoded."""
        can_id, data = frame.can_id, frame.data
        n = self._pdu_len[can_id >> 16 & 0xFF]
        if not self._auth.authentic(can_id, data, n, fresh):  # type: ignore[union-attr]
            return (self._memo_key, None, "auth_mac", fresh, data, t, tfv)
        return self._decoded(can_id, data[:n], t, fresh, tfv)

    def _decoded(self, can_id: int, pdu: bytes, t: float, fresh: int,
                 tfv: int) -> tuple[Any, ...]:
        codec = self.codec
        try:
            return (self._memo_key, codec.decode_frame(can_id, pdu), None, fresh, pdu, t, tfv)
        except codec.DecodeError as e:
            return (self._memo_key, None, e.reason, fresh, pdu, t, tfv)

    def _take_in(self, decoded: tuple[str, int, int, int, Any], now: float, can_id: int,
                 data: bytes) -> None:
        """A decoded frame ``(kind, source, destination, counter, payload)``
        (``data``: its authentic PDU, to tell conflicting copies apart)."""
        kind, sa, da, seq, payload = decoded
        dropped = self._stats.dropped
        if sa == self.address:
            dropped["own_address"] += 1      # someone claims to be me
            return
        if kind == "bcast":
            self._receive_bcast(sa, seq, payload, now, can_id, data)  # type: ignore[arg-type]
            return
        if kind in ("beacon_kin", "beacon_pose"):
            self._receive_beacon(kind, sa, payload, now)  # type: ignore[arg-type]
            return
        if kind not in ("ack", "taken", "offer", "withdraw"):
            dropped["not_v2v"] += 1              # an in-vehicle frame on the V2V medium
            return
        if da != self.address:
            self._stats.not_for_me += 1
            return
        if not 0 <= sa < 254:
            dropped["field"] += 1
            return
        if kind == "ack":
            out = self._out.get(sa)
            fl = out.inflight if out is not None else None
            if fl is not None and fl.index & 0xF == seq:
                out.inflight = None            # type: ignore[union-attr]
                self._pump_stream(sa, out, now)  # type: ignore[arg-type]
            return
        # a reliable frame: acknowledge every copy, deliver the next expected one
        can_id, data = self.codec.encode_ack(self.address, sa, seq)
        self._transmit(can_id, data, now)
        self._stats.acks_sent += 1
        expect = self._expect.get(sa, 0)
        ahead = (seq - expect) & 0xF
        if ahead >= 8:                       # up to eight behind: a copy already taken
            self._stats.duplicates += 1
            taken = self._last_rx.get(sa, {}).get(seq)
            if taken is not None and taken != data:
                self._stats.conflicts += 1
            return
        if ahead:                            # the peer gave up on the frames between
            self._stats.skipped += ahead
            expect += ahead
        self._expect[sa] = expect + 1
        self._last_rx.setdefault(sa, {})[seq] = data
        if kind == "offer":
            chan, values = payload  # type: ignore[misc]
            self._inbox.append(Offer(sa, self.address, expect, chan, values))
        elif kind == "withdraw":
            # the offer numbered ``payload`` in the peer's stream (my Offer.seq)
            self._inbox.append(Withdraw(sa, self.address, payload))  # type: ignore[arg-type]
        else:
            key = (sa, payload)
            mine = self._pending.pop(key, None)  # type: ignore[arg-type]
            if mine is None:
                mine = self._withdrawn.pop(key, None)  # type: ignore[arg-type]
            if mine is None:
                dropped["stale_taken"] += 1
                return
            self._inbox.append(Taken(sa, self.address, mine))

    def _receive_bcast(self, sa: int, seq: int, values: tuple[Value, ...], now: float,
                       can_id: int, data: bytes) -> None:
        seen = self._bcast_seen.get(sa)
        if seen is None:
            seen = self._bcast_seen[sa] = deque()
        window = self.reliability.dup_window_s
        while seen and now - seen[0][1] > window:
            seen.popleft()
        if any(s == seq for s, _ in seen):
            self._stats.bcast_duplicates += 1
            return
        seen.append((seq, now))
        frames = self._bcast_bytes.setdefault(sa, {})
        key = can_id.to_bytes(4, "big") + data
        if key in frames and now - frames[key] > window:
            self._stats.bcast_repeats += 1
        frames[key] = now
        if len(frames) > 64:                        # bounded: the oldest is forgotten
            del frames[min(frames, key=frames.__getitem__)]
        self._inbox.append(Broadcast(sa, values))

    def _receive_beacon(self, kind: str, sa: int, payload: tuple[float, ...], now: float) -> None:
        self._stats.beacons += 1
        other = self._halves.get(sa)
        ms = int(payload[0])
        if other is not None and other[0] == ms and (kind == "beacon_kin") != (len(other[1]) == 4):
            kin, pose = (payload, other[1]) if kind == "beacon_kin" else (other[1], payload)
            roles = self.codec.ROLES
            r = int(pose[5])
            self._beacons[sa] = Beacon(sa, ms, now, kin[1], pose[1], pose[2], kin[2], kin[3],
                                       pose[3], int(pose[4]), roles[r] if r < len(roles) else None)
            del self._halves[sa]
        else:
            self._halves[sa] = (ms, payload)
