"""A simulated-time CAN bus: the V2V medium between vehicles and each
vehicle's own bus, for the simulator and for python-can users.

Design around python-can's facts (``docs/sources.md``, "python-can"): time is the
bus's own (``advance(until)`` moves it; nothing runs on wall-clock time),
every delivered frame is a fresh copy stamped with the simulated time it
arrives (``msg.timestamp``), and a node's :meth:`SimNode.recv` drains and
filters itself, so software filters never break ``recv(timeout=0)``.

Model:

* a frame sent at simulated time *t* (``max(bus.now, msg.timestamp)``) waits
  in the queue; when the bus is idle, the frames ready compete and the lowest
  identifier wins (arbitration; equal IDs in queueing order);
* it occupies the bus for its exact length with bit stuffing
  (:func:`picc.can.frames.frame_bits`) at ``bitrate`` (CAN FD data phase at
  ``data_bitrate``), then reaches every other node at the frame's end;
* faults, drawn from ``random.Random(seed)`` per delivery: loss, extra delay
  (which can reorder frames), duplication, corruption (one data bit flipped,
  as if it had escaped the CRC — the controllers' own CRC catches it);
* with ``radio_range_m`` and ``position(address)`` (metres along the road, or
  an ``(x, y)`` pair), a frame reaches only nodes within range of the sender,
  positions read once per :meth:`SimBus.advance` (the loop owns time: the
  plant does not move while the bus runs to the next period);
* :meth:`SimBus.stats` reports frames, bits, load overall and the maximum per
  ``window_s`` window, and queueing + transmission latency.

Available to python-can as ``can.Bus(interface="picc-sim", channel="v2v",
address=3)`` through the ``can.interface`` entry point: nodes of the same
channel name share one :class:`SimBus` (:func:`get_bus` returns it, to advance
its time).
"""

from __future__ import annotations

import copy
import heapq
import math
import random
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import can

from picc.can.endpoint import CanEndpoint, Reliability
from picc.can.frames import (
    FD_LENGTHS,
    FrameBits,
    any_frame_bits,
    arbitration_key,
    fd_length,
    frame_bits,
    frame_time_s,
)

if TYPE_CHECKING:
    from picc.can.logs import RunLog

Position = Callable[[int], "float | tuple[float, float]"]


@dataclass(frozen=True, slots=True)
class Faults:
    """Per-delivery fault probabilities; ``delay_s`` bounds the extra delay."""

    loss: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0


@dataclass
class BusStats:
    """What a run put on the bus."""

    frames: int = 0
    bits: int = 0
    stuff_bits: int = 0
    busy_s: float = 0.0
    duration_s: float = 0.0
    load: float = 0.0                     # busy time / elapsed time
    max_window_load: float = 0.0          # the busiest window
    latency_median_s: float = 0.0         # queued -> end of frame
    latency_max_s: float = 0.0
    deliveries: int = 0
    lost: int = 0
    out_of_range: int = 0
    delayed: int = 0
    duplicated: int = 0
    corrupted: int = 0
    foreign_source: int = 0               # 29-bit frames whose SA is not the sender's address
    remote_frames: int = 0
    error_frames: int = 0
    malformed: int = 0                    # frames no controller could put on a bus: dropped
    frames_by_id: dict[int, int] = field(default_factory=dict)


class SimNode(can.BusABC):
    """One node on a :class:`SimBus`; a python-can bus."""

    def __init__(self, channel: Any = "v2v", can_filters: Any = None, *,
                 simbus: SimBus | None = None, address: int | None = None,
                 receive_own_messages: bool = False, **kwargs: object) -> None:
        super().__init__(channel=channel, can_filters=can_filters)
        self.simbus = simbus if simbus is not None else get_bus(str(channel), **kwargs)
        self.address = address
        self.receive_own_messages = receive_own_messages
        self.channel_info = f"picc simulated bus {channel!r}"
        self._rx: list[can.Message] = []
        self._rx_head = 0
        self.simbus._attach(self)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg`` at simulated time ``max(bus.now, msg.timestamp)``.

        As a CAN controller's driver does, this refuses what no bus can carry
        (more than 8 data bytes classic, 64 FD; an ID beyond 11 or 29 bits)
        with :class:`can.CanOperationError`, and pads a CAN FD payload between
        the DLC steps (13 bytes) with zeros to the next (16), as SocketCAN does.
        Remote and error frames are carried (receivers see their flags)."""
        n = len(msg.data) if msg.data is not None else 0
        if msg.is_fd and n > 64 or not msg.is_fd and n > 8:
            raise can.CanOperationError(f"{n} data bytes do not fit the frame")
        limit = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
        if not 0 <= msg.arbitration_id <= limit and not msg.is_error_frame:
            raise can.CanOperationError(f"ID {msg.arbitration_id:#x} does not fit "
                                        f"{'29' if msg.is_extended_id else '11'} bits")
        if msg.is_fd and n not in FD_LENGTHS:
            msg = copy.copy(msg)
            msg.data = bytearray(bytes(msg.data) + bytes(fd_length(n) - n))
            msg.dlc = len(msg.data)
        self.simbus._enqueue(self, msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._rx_head < len(self._rx):
            msg = self._rx[self._rx_head]
            self._rx_head += 1
            if self._rx_head > 1024:
                del self._rx[: self._rx_head]
                self._rx_head = 0
            return msg, False
        return None, False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next delivered frame that passes the filters, or None at once
        (simulated time does not pass while a caller waits: advance the bus)."""
        while True:
            msg, _ = self._recv_internal(0.0)
            if msg is None:
                return None
            if self._matches_filters(msg):
                return msg

    def pending(self) -> int:
        """Frames delivered and not yet received."""
        return len(self._rx) - self._rx_head

    def shutdown(self) -> None:
        self.simbus._detach(self)
        super().shutdown()

    def __del__(self) -> None:
        # a simulated node holds no OS resource: no "not properly shut down" warning
        pass


class SimBus:
    """A simulated-time CAN bus; see the module docstring."""

    def __init__(self, bitrate: float = 500_000, *, data_bitrate: float = 2_000_000,
                 seed: int = 0, faults: Faults | None = None,
                 radio_range_m: float | None = None, position: Position | None = None,
                 window_s: float = 0.1, name: str = "v2v") -> None:
        self.bitrate = float(bitrate)
        self.data_bitrate = float(data_bitrate)
        self.faults = faults or Faults()
        self.radio_range_m = radio_range_m
        self.position = position
        self.window_s = window_s
        self.name = name
        self.now = 0.0
        self._rng = random.Random(seed)
        self._nodes: list[SimNode] = []
        self._queue: list[tuple[float, int, tuple[int, int, int], SimNode, can.Message]] = []
        self._deliveries: list[tuple[float, int, SimNode, can.Message]] = []
        self._order = 0
        self._free_at = 0.0
        self._stats = BusStats()
        self._latencies: list[float] = []
        self._window_busy: dict[int, float] = {}
        self._listeners: list[Callable[[can.Message], object]] = []
        self._positions: dict[int, float | tuple[float, float]] = {}   # read once per advance

    # ------------------------------------------------------------ nodes
    def channel(self, address: int | None = None, **kwargs: Any) -> SimNode:
        """A new node (a python-can bus) for the vehicle at ``address``."""
        return SimNode(self.name, simbus=self, address=address, **kwargs)

    def endpoint(self, address: int, codec: ModuleType,
                 reliability: Reliability | None = None) -> CanEndpoint:
        """A runtime Endpoint for vehicle ``address`` on a new node of this bus."""
        return CanEndpoint(self.channel(address), address, codec, reliability)

    def close(self) -> None:
        """Shut every node down."""
        for node in list(self._nodes):
            node.shutdown()

    def log(self, path: str) -> RunLog:
        """Write every frame of the run to ``path`` (``.log`` candump by default,
        ``.asc``, ``.blf``); close the returned log at the end."""
        from picc.can.logs import RunLog  # cantools: only when a log is written
        run_log = RunLog(path, channel=self.name)
        self.add_listener(run_log)
        return run_log

    def add_listener(self, listener: Callable[[can.Message], object]) -> None:
        """Call ``listener(msg)`` for every frame as it ends on the bus (a
        ``can.Logger`` writes the run's log this way), stamped with the simulated
        time the frame started."""
        self._listeners.append(listener)

    def _attach(self, node: SimNode) -> None:
        self._nodes.append(node)

    def _detach(self, node: SimNode) -> None:
        if node in self._nodes:
            self._nodes.remove(node)

    def _enqueue(self, node: SimNode, msg: can.Message) -> None:
        t = max(self.now, msg.timestamp or 0.0)
        self._order += 1
        key = arbitration_key(msg.arbitration_id, msg.is_extended_id)
        heapq.heappush(self._queue, (t, self._order, key, node, copy.copy(msg)))

    # ------------------------------------------------------------ time
    def advance(self, until: float) -> None:
        """Run the bus to simulated time ``until``: transmit what starts by then
        and deliver, in time order, what has arrived by then.  Positions for the
        radio range are read once per call."""
        self._positions.clear()
        q = self._queue
        while q:
            start = max(self._free_at, q[0][0])
            if start > until:
                break
            # arbitration among the frames ready at ``start``
            ready = []
            while q and q[0][0] <= start:
                ready.append(heapq.heappop(q))
            ready.sort(key=lambda e: (e[2], e[1]))
            winner, rest = ready[0], ready[1:]
            for e in rest:
                heapq.heappush(q, e)
            self._transmit(start, winner)
        d = self._deliveries
        while d and d[0][0] <= until:
            t, _, node, msg = heapq.heappop(d)
            msg.timestamp = t
            node._rx.append(msg)
        self.now = max(self.now, until)

    def _transmit(self, start: float,
                  entry: tuple[float, int, tuple[int, int, int], SimNode, can.Message]) -> None:
        ready_t, _, _, sender, msg = entry
        can_id = msg.arbitration_id
        data = bytes(msg.data or b"")
        s = self._stats
        special = msg.is_remote_frame or msg.is_error_frame
        try:
            if special:
                bits = any_frame_bits(can_id & 0x1FFFFFFF, data, msg.is_extended_id, False,
                                      False, msg.is_remote_frame, msg.is_error_frame,
                                      msg.dlc)
            else:
                bits = frame_bits(can_id, data, msg.is_extended_id, msg.is_fd,
                                  msg.bitrate_switch)
        except ValueError:            # queued around send(): nothing a bus could carry
            s.malformed += 1
            return
        dur = frame_time_s(bits, self.bitrate, self.data_bitrate if msg.bitrate_switch else None)
        end = start + dur
        self._free_at = end
        if special:
            self._special(start, end, dur, bits, sender, msg)
            return
        s.frames += 1
        s.bits += bits.total
        s.stuff_bits += bits.stuff
        s.busy_s += dur
        s.frames_by_id[can_id] = s.frames_by_id.get(can_id, 0) + 1
        if msg.is_extended_id and sender.address is not None \
                and can_id & 0xFF != sender.address:
            s.foreign_source += 1      # the medium sees it; a receiver only sees the claim
        self._latencies.append(end - ready_t)
        w = self.window_s
        t = start
        while t < end - 1e-15:
            k = math.floor(t / w + 1e-12)
            seg_end = min(end, (k + 1) * w)
            self._window_busy[k] = self._window_busy.get(k, 0.0) + (seg_end - t)
            t = seg_end
        if self._listeners:
            logged = copy.copy(msg)
            logged.timestamp = start
            logged.channel = self.name
            for listener in self._listeners:
                listener(logged)
        f = self.faults
        rng = self._rng
        src_pos = self._pos(sender.address)
        ext, fd, brs, name = msg.is_extended_id, msg.is_fd, msg.bitrate_switch, self.name
        faulty = bool(f.loss or f.delay or f.duplicate or f.corrupt)
        push, deliveries, message = heapq.heappush, self._deliveries, can.Message
        for node in self._nodes:
            if node is sender and not node.receive_own_messages:
                continue
            if src_pos is not None and node is not sender \
                    and not self._in_range(src_pos, node.address):
                s.out_of_range += 1
                continue
            if not faulty:                 # the common case, kept short
                self._order += 1
                push(deliveries, (end, self._order, node, message(
                    timestamp=end, arbitration_id=can_id, is_extended_id=ext, data=data,
                    is_fd=fd, bitrate_switch=brs, is_rx=node is not sender, channel=name)))
                s.deliveries += 1
                continue
            if f.loss and rng.random() < f.loss:
                s.lost += 1
                continue
            at = end
            if f.delay and rng.random() < f.delay:
                at += rng.uniform(0.0, f.delay_s)
                s.delayed += 1
            copies = 1
            if f.duplicate and rng.random() < f.duplicate:
                copies = 2
                s.duplicated += 1
            for i in range(copies):
                out = can.Message(timestamp=at, arbitration_id=can_id,
                                  is_extended_id=msg.is_extended_id, data=bytearray(data),
                                  is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
                                  is_rx=node is not sender, channel=self.name)
                if f.corrupt and rng.random() < f.corrupt and data:
                    bit = rng.randrange(len(data) * 8)
                    out.data[bit // 8] ^= 1 << (bit % 8)
                    s.corrupted += 1
                self._order += 1
                heapq.heappush(self._deliveries, (at + i * dur, self._order, node, out))
                s.deliveries += 1

    def _special(self, start: float, end: float, dur: float, bits: FrameBits, sender: SimNode,
                 msg: can.Message) -> None:
        """A remote or error frame: it takes the bus and reaches every node
        (no faults drawn: it carries no data to lose or corrupt)."""
        s = self._stats
        s.frames += 1
        s.bits += bits.total
        s.busy_s += dur
        if msg.is_error_frame:
            s.error_frames += 1
        else:
            s.remote_frames += 1
        self._window_busy[math.floor(start / self.window_s + 1e-12)] = \
            self._window_busy.get(math.floor(start / self.window_s + 1e-12), 0.0) + dur
        for listener in self._listeners:
            logged = copy.copy(msg)
            logged.timestamp = start
            listener(logged)
        for node in self._nodes:
            if node is sender and not node.receive_own_messages:
                continue
            out = copy.copy(msg)
            out.timestamp = end
            out.is_rx = node is not sender
            out.channel = self.name
            self._order += 1
            heapq.heappush(self._deliveries, (end, self._order, node, out))
            s.deliveries += 1

    def _pos(self, address: int | None) -> float | tuple[float, float] | None:
        if self.radio_range_m is None or self.position is None or address is None:
            return None
        cache = self._positions
        pos = cache.get(address)
        if pos is None:
            pos = cache[address] = self.position(address)
        return pos

    def _in_range(self, src: float | tuple[float, float] | None, address: int | None) -> bool:
        if src is None or address is None:
            return True
        dst = self._pos(address)
        if dst is None:
            return True
        if isinstance(src, tuple) and isinstance(dst, tuple):
            dist = math.hypot(src[0] - dst[0], src[1] - dst[1])
        else:
            dist = abs(float(src) - float(dst))  # type: ignore[arg-type]
        return dist <= self.radio_range_m  # type: ignore[operator]

    # ------------------------------------------------------------ report
    def stats(self) -> BusStats:
        """Counts so far (load over ``[0, now]``)."""
        s = self._stats
        s.duration_s = self.now
        s.load = s.busy_s / self.now if self.now > 0 else 0.0
        s.max_window_load = max(self._window_busy.values(), default=0.0) / self.window_s
        lat = sorted(self._latencies)
        if lat:
            s.latency_median_s = lat[len(lat) // 2]
            s.latency_max_s = lat[-1]
        return s

    def window_loads(self) -> list[float]:
        """Bus load of each ``window_s`` window from 0 to ``now``."""
        n = max(1, math.ceil(self.now / self.window_s))
        return [self._window_busy.get(k, 0.0) / self.window_s for k in range(n)]


# ------------------------------------------------------------ python-can interface
_BUSES: dict[str, SimBus] = {}


def get_bus(channel: str = "v2v", **kwargs: Any) -> SimBus:
    """The :class:`SimBus` behind python-can channel ``channel`` (made on first use
    with ``kwargs``: ``bitrate``, ``data_bitrate``, ``seed``...)."""
    bus = _BUSES.get(channel)
    if bus is None:
        allowed = {k: v for k, v in kwargs.items()
                   if k in ("bitrate", "data_bitrate", "seed", "faults", "radio_range_m",
                            "position", "window_s")}
        bus = _BUSES[channel] = SimBus(name=channel, **allowed)
    return bus


def reset_buses(names: Iterable[str] | None = None) -> None:
    """Forget the python-can channels (all, or ``names``)."""
    for n in list(_BUSES if names is None else names):
        _BUSES.pop(n, None)


class SimBusInterface(SimNode):
    """``can.Bus(interface="picc-sim", channel=..., address=...)``."""
