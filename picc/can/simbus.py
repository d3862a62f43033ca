"""A simulated-time CAN bus: the V2V medium between vehicles and each
vehicle's own bus, for the simulator and for python-can users.

Design around python-can's facts (``docs/sources.md``, "python-can"): time
is the bus's own (``advance(until)`` moves it; nothing runs on wall-clock
time), every frame :meth:`SimNode.recv` returns is a fresh ``can.Message``
stamped with the simulated time it arrived (``msg.timestamp``), and a node's
:meth:`SimNode.recv` drains and filters itself, so software filters never
break ``recv(timeout=0)``.  Inside the bus a frame is one shared, unchanging
record for all its receivers: a :class:`~picc.can.endpoint.CanEndpoint` on a
node takes those records directly and decodes each frame once per bus, so a
simulated run makes no python-can message per receiver.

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

import bisect
import functools
import heapq
import math
import operator
import random
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import can

from picc.can.endpoint import CanEndpoint, Reliability
from picc.can.frames import (
    FD_LENGTHS,
    FrameBits,
    any_frame_bits,
    data_frame_bits,
    fd_length,
    frame_time_s,
)

if TYPE_CHECKING:
    from picc.can.logs import RunLog

Position = Callable[[int], "float | tuple[float, float]"]
# a screen's check of frames of a set queued in bulk: see SimNode.set_screen
CheckMany = Callable[[Any, Any, Any], "tuple[dict[str, int], list[int]]"]


@dataclass(frozen=True, slots=True)
class Faults:
    """Per-delivery fault probabilities; ``delay_s`` bounds the extra delay."""

    loss: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0


NO_FAULTS = Faults()
_NONE: tuple[tuple[float, _Frame], ...] = ()
_FD_SIZES = frozenset(FD_LENGTHS)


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


class _Frame:
    """A frame as the medium carries it, shared by all its receivers and never
    changed (a corrupted copy is a frame of its own).  ``decoded`` keeps the
    first receiver's decoding, ``(codec, result, reason)``, for the others
    that decode it with the same codec: a frame is decoded once per bus.
    ``wire`` keeps what its transmission took, ``(bits, stuff bits,
    seconds)`` on its sender's bus, once it has been transmitted: a record
    queued again (:meth:`SimNode.send_record`) is timed once."""

    __slots__ = ("brs", "can_id", "data", "decoded", "ext", "fd", "key", "sender", "wire")
    remote = False                    # remote and error frames carry no data to decode:
    error = False                     # _SpecialFrame

    def __init__(self, sender: SimNode, can_id: int, data: bytes, ext: bool, fd: bool,
                 brs: bool) -> None:
        self.sender = sender
        self.can_id = can_id
        self.data = data
        self.ext = ext
        self.fd = fd
        self.brs = brs
        self.decoded: tuple[Any, ...] | None = None
        self.wire: tuple[int, int, float] | None = None
        # the arbitration key, set by SimNode.frame on a record (see _enqueue)
        self.key = 0

    @property
    def dlc(self) -> int:
        return len(self.data)

    def message(self, timestamp: float, channel: str, is_rx: bool) -> can.Message:
        """A fresh python-can message of this frame (for python-can callers)."""
        msg = can.Message(timestamp=timestamp, arbitration_id=self.can_id,
                          is_extended_id=self.ext, data=bytearray(self.data), is_fd=self.fd,
                          bitrate_switch=self.brs, is_rx=is_rx, channel=channel,
                          is_remote_frame=self.remote, is_error_frame=self.error,
                          check=False)
        msg.dlc = self.dlc
        return msg


class _SpecialFrame(_Frame):
    """A remote or error frame (``dlc``: the length a remote frame asks for)."""

    __slots__ = ("_dlc", "error", "remote")

    def __init__(self, sender: SimNode, can_id: int, data: bytes, ext: bool, remote: bool,
                 error: bool, dlc: int) -> None:
        super().__init__(sender, can_id, data, ext, False, False)
        self.remote = remote
        self.error = error
        self._dlc = dlc

    @property
    def dlc(self) -> int:
        return self._dlc


class _FrameSet:
    """Frame records of one node, timed once, to queue in bulk many times
    (:meth:`SimNode.frame_set`, :meth:`SimNode.send_set`): a flood's pool.
    ``dur`` holds each record's time on the wire, ``counts`` its
    transmissions not yet added to the bus's counts (``sent``: the records
    of runs transmitted since they were last added up), ``memo`` what a
    screen keeps per record (by its key, for ``check_many``: see
    :meth:`SimNode.set_screen`).  Plain lists throughout: a run is tens of
    frames, where a list's work per frame costs less than an array's per call."""

    __slots__ = ("counts", "dur", "frames", "memo", "sender", "sent")

    def __init__(self, sender: SimNode, frames: list[_Frame], dur: list[float]) -> None:
        self.sender = sender
        self.frames = frames
        self.dur = dur
        self.counts: Counter[int] = Counter()
        self.sent: list[list[int]] = []
        self.memo: dict[object, Any] = {}

    def fold(self) -> None:
        """Add ``sent`` up into ``counts``."""
        for run in self.sent:
            self.counts.update(run)
        self.sent.clear()


class _Batch:
    """Frames of a set queued in one call, in time order: ``idx`` (which
    record), ``times`` (when each is ready), ``order`` (the queueing order of
    the first; the others follow), ``head`` (the first not yet on the bus).
    What does not depend on the other traffic is worked out here, once:
    each one's end if it starts when it is ready (``ends``), its time on the
    wire (``dur``), and where the next is ready before it would end
    (``late``: positions ``i`` with ``ends[i] > times[i + 1]``)."""

    __slots__ = ("dur", "ends", "fset", "head", "idx", "late", "order", "times")

    def __init__(self, fset: _FrameSet, idx: list[int], times: list[float], order: int) -> None:
        self.fset = fset
        self.idx = idx
        self.times = times
        self.order = order
        self.head = 0
        self.dur = dur = list(map(fset.dur.__getitem__, idx))
        self.ends = ends = list(map(operator.add, times, dur))
        self.late = [i for i, (e, t) in enumerate(zip(ends, times[1:])) if e > t] \
            if max(map(operator.sub, ends[:-1], times[1:]), default=0.0) > 0.0 else []

    def entry(self) -> tuple[float, int, int, SimNode, _Frame]:
        """The head as a queue entry (as :meth:`SimNode.send_record` makes it); moves on."""
        h = self.head
        self.head = h + 1
        frame = self.fset.frames[self.idx[h]]
        return (self.times[h], self.order + h, frame.key, frame.sender, frame)


class _Chunk:
    """Consecutive frames of a set that went on the bus alone, one after the
    other, delivered as one entry of the bus's FIFO: ``idx`` which records,
    ``t`` their arrival times, ``order`` the delivery order of the first."""

    __slots__ = ("fset", "idx", "order", "t")

    def __init__(self, fset: _FrameSet, idx: list[int], t: list[float], order: int) -> None:
        self.fset = fset
        self.idx = idx
        self.t = t
        self.order = order

    def entries(self) -> list[tuple[float, _Frame]]:
        """``(arrival, frame)`` of each, in order."""
        frames = self.fset.frames
        return [(t, frames[i]) for t, i in zip(self.t, self.idx)]

    def split(self, until: float) -> tuple[_Chunk | None, _Chunk | None]:
        """The frames arrived by ``until`` and the others (None: none)."""
        j = bisect.bisect_right(self.t, until)
        if j == 0:
            return None, self
        if j == len(self.t):
            return self, None
        return (_Chunk(self.fset, self.idx[:j], self.t[:j], self.order),
                _Chunk(self.fset, self.idx[j:], self.t[j:], self.order + j))

    def fifo_entry(self, receivers: tuple[SimNode, ...]) -> tuple[float, int, Any, Any]:
        return (self.t[-1], self.order, receivers, self)


class SimNode(can.BusABC):
    """One node on a :class:`SimBus`; a python-can bus.

    python-can callers see fresh ``can.Message`` objects (:meth:`recv`); a
    :class:`~picc.can.endpoint.CanEndpoint` on the node takes the shared
    frames themselves (:meth:`take_frames`, :meth:`send_frame`), so that the
    simulated medium makes no message object per receiver."""

    def __init__(self, channel: Any = "v2v", can_filters: Any = None, *,
                 simbus: SimBus | None = None, address: int | None = None,
                 receive_own_messages: bool = False, receive: bool = True,
                 **kwargs: object) -> None:
        super().__init__(channel=channel, can_filters=can_filters)
        self.simbus = simbus if simbus is not None else get_bus(str(channel), **kwargs)
        self.address = address
        self.receive_own_messages = receive_own_messages
        self.receive = receive          # False: a node that only sends (nothing is kept for it)
        self.channel_info = f"picc simulated bus {channel!r}"
        self._rx: list[tuple[float, _Frame]] = []
        self._rx_head = 0
        # (key, check, counts, check_many): see set_screen
        self._screen: tuple[object, Callable[[_Frame, float], tuple[Any, ...]], Any,
                            CheckMany | None] | None = None
        self.simbus._attach(self)

    def set_screen(self, key: object, check: Callable[[_Frame, float], tuple[Any, ...]],
                   counts: Any, check_many: CheckMany | None = None) -> Callable[[], None]:
        """Have the bus check every frame for this node on delivery: ``check(frame,
        t)`` returns ``(key, decoded, reason, ...)`` and is called once per frame
        for all the nodes with the same ``key`` (kept on the frame, as
        ``frame.decoded``); a frame with a ``reason`` is not handed over but
        counted, in ``counts.frames_received`` and ``counts.dropped[reason]``.
        ``check_many(fset, idx, t)``, if given, does the same for frames of a
        set queued in bulk (:meth:`send_set`): records ``fset.frames[idx[i]]``
        arriving at ``t[i]`` (arrays), each judged as ``check`` would; it returns
        ``({reason: frames refused}, positions of the frames that pass)`` and may
        keep what it needs per record in ``fset.memo[key]``.  Returns the
        function that brings ``counts`` up to date."""
        self._screen = (key, check, counts, check_many)
        self.simbus._rescreen()
        return self.simbus.fold_screened

    def _apply_filters(self, filters: Any) -> None:
        """python-can filters on this node: its frames then go through
        :meth:`recv` and the filters, and no screen refuses (and counts) frames
        for it that the filters would not pass."""
        # read by CanEndpoint.poll each period, where the filters property
        # (python-can's) would cost a call
        self.unfiltered = not filters
        if filters and getattr(self, "_screen", None) is not None:
            self._screen = None
            self.simbus._rescreen()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg`` at simulated time ``max(bus.now, msg.timestamp)``.

        As a CAN controller's driver does, this refuses what no bus can carry
        (more than 8 data bytes classic, 64 FD; an ID beyond 11 or 29 bits)
        with :class:`can.CanOperationError`, and pads a CAN FD payload between
        the DLC steps (13 bytes) with zeros to the next (16), as SocketCAN does.
        Remote and error frames are carried (receivers see their flags)."""
        data = bytes(msg.data) if msg.data is not None else b""
        if msg.is_remote_frame or msg.is_error_frame:
            self._check(msg.arbitration_id, len(data), msg.is_fd, msg.is_extended_id,
                        msg.is_error_frame)
            self.simbus._enqueue(self, msg.timestamp or 0.0, _SpecialFrame(
                self, msg.arbitration_id, data, msg.is_extended_id, msg.is_remote_frame,
                msg.is_error_frame, msg.dlc))
            return
        self.send_frame(msg.arbitration_id, data, msg.timestamp or 0.0, msg.is_fd,
                        msg.bitrate_switch, msg.is_extended_id)

    def send_frame(self, can_id: int, data: bytes, timestamp: float, fd: bool = False,
                   brs: bool = False, extended: bool = True) -> None:
        """:meth:`send` of a data frame without a ``can.Message``: queue ``data``
        (bytes) at ``max(bus.now, timestamp)``."""
        n = len(data)
        if n > 8 and (not fd or n > 64) or not 0 <= can_id <= (0x1FFFFFFF if extended else 0x7FF):
            self._check(can_id, n, fd, extended, False)        # raises
        if fd and n not in _FD_SIZES:
            data = data + bytes(fd_length(n) - n)
        bus = self.simbus
        bus._order += 1                 # SimBus._enqueue, inline: a flood's hot path
        heapq.heappush(bus._queue, (max(timestamp, bus.now), bus._order,
                                    (can_id >> 18 << 19 | 1 << 18 | can_id & 0x3FFFF)
                                    if extended else can_id << 19,
                                    self, _Frame(self, can_id, data, extended, fd, brs)))

    def frame(self, can_id: int, data: bytes, fd: bool = False, brs: bool = False,
              extended: bool = True) -> _Frame:
        """A data frame of this node as the medium carries it, to queue once or
        many times with :meth:`send_record` (checked and padded as
        :meth:`send_frame` does)."""
        n = len(data)
        if n > 8 and (not fd or n > 64) or not 0 <= can_id <= (0x1FFFFFFF if extended else 0x7FF):
            self._check(can_id, n, fd, extended, False)        # raises
        if fd and n not in _FD_SIZES:
            data = data + bytes(fd_length(n) - n)
        record = _Frame(self, can_id, bytes(data), extended, fd, brs)
        record.key = (can_id >> 18 << 19 | 1 << 18 | can_id & 0x3FFFF) if extended \
            else can_id << 19
        return record

    def frame_set(self, frames: Iterable[_Frame]) -> _FrameSet:
        """Records of this node (:meth:`frame`) to queue in bulk with
        :meth:`send_set`, each timed on the wire once, here."""
        records = list(frames)
        if any(f.sender is not self for f in records):
            raise ValueError("a frame record is queued by the node that made it")
        bus = self.simbus
        dur = []
        for f in records:
            if f.wire is None:
                f.wire = bus._wire(f)
            dur.append(f.wire[2])
        fset = _FrameSet(self, records, dur)
        bus._sets.append(fset)
        return fset

    def send_set(self, fset: _FrameSet, idx: Any, times: Any) -> None:
        """Queue record ``fset.frames[idx[i]]`` at ``max(bus.now, times[i])`` for
        each ``i``, in that order: what :meth:`send_record` of each would do, in
        one call (``times`` not falling; each frame still takes the bus, goes
        through arbitration and reaches every receiver, but a run of them that
        go on the bus alone is timed, counted and delivered at once)."""
        if fset.sender is not self:
            raise ValueError("a frame set is queued by the node that made it")
        bus = self.simbus
        if type(idx) is not list:
            idx = list(map(int, idx.tolist() if hasattr(idx, "tolist") else idx))
        if type(times) is not list:
            times = list(map(float, times.tolist() if hasattr(times, "tolist") else times))
        n = len(idx)
        if n != len(times):
            raise ValueError("a frame set's indices and times differ in length")
        if not n:
            return
        if min(idx) < 0 or max(idx) >= len(fset.frames):
            raise IndexError("a frame set's index out of range")
        now = bus.now
        if times[0] < now:
            times = [max(t, now) for t in times]
        pending = bus._bulk
        if not all(map(operator.le, times, times[1:])) \
                or pending and pending[-1].times[-1] > times[0]:
            for i, t in zip(idx, times):                 # out of order: one by one
                self.send_record(fset.frames[i], t)
            return
        pending.append(_Batch(fset, idx, times, bus._order + 1))
        bus._order += n

    def send_record(self, frame: _Frame, timestamp: float) -> None:
        """Queue ``frame`` (made by :meth:`frame` of this node) at
        ``max(bus.now, timestamp)``: the same bytes as a new frame each time,
        timed on the wire once (``frame.wire``)."""
        if frame.sender is not self:
            raise ValueError("a frame record is queued by the node that made it")
        bus = self.simbus
        bus._order += 1
        heapq.heappush(bus._queue, (max(timestamp, bus.now), bus._order, frame.key, self, frame))

    @staticmethod
    def _check(can_id: int, n: int, fd: bool, extended: bool, error: bool) -> None:
        if fd and n > 64 or not fd and n > 8:
            raise can.CanOperationError(f"{n} data bytes do not fit the frame")
        limit = 0x1FFFFFFF if extended else 0x7FF
        if not 0 <= can_id <= limit and not error:
            raise can.CanOperationError(f"ID {can_id:#x} does not fit "
                                        f"{'29' if extended else '11'} bits")

    def has_frames(self) -> bool:
        """Whether a frame was delivered to the node and not yet received."""
        return self._rx_head < len(self._rx)

    def take_frames(self) -> Sequence[tuple[float, _Frame]]:
        """Every frame delivered and not yet received, with its arrival time, in
        order (unfiltered: for a caller that filters itself)."""
        rx, head = self._rx, self._rx_head
        if not rx:
            return _NONE              # the common case in a fleet: nothing arrived
        self._rx = []
        self._rx_head = 0
        return rx[head:] if head else rx

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._rx_head < len(self._rx):
            t, fr = self._rx[self._rx_head]
            self._rx_head += 1
            if self._rx_head > 1024:
                del self._rx[: self._rx_head]
                self._rx_head = 0
            return fr.message(t, self.simbus.name, fr.sender is not self), False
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

    # slots: more attributes than CPython shares the keys of (30); a dict of
    # its own per bus would be read all over at every advance (``__dict__``,
    # ``__weakref__``: other attributes and weak references as before)
    __slots__ = ("__dict__", "__weakref__", "_bitrate", "_bulk", "_data_bitrate", "_deliveries",
                 "_everyone", "_faults", "_faulty", "_fifo", "_free_at", "_latencies",
                 "_listeners", "_nodes", "_order", "_queue", "_reach", "_ready", "_resent",
                 "_rng", "_screened", "_screening", "_sets", "_split", "_stats", "_where",
                 "_where_of", "_window_busy", "name", "now", "position", "radio_range_m",
                 "window_s")

    def __init__(self, bitrate: float = 500_000, *, data_bitrate: float = 2_000_000,
                 seed: int = 0, faults: Faults | None = None,
                 radio_range_m: float | None = None, position: Position | None = None,
                 window_s: float = 0.1, name: str = "v2v") -> None:
        self._bitrate = float(bitrate)
        self._data_bitrate = float(data_bitrate)
        self.faults = faults or NO_FAULTS           # sets _faulty
        self.radio_range_m = radio_range_m
        self.position = position
        self.window_s = window_s
        self.name = name
        self.now = 0.0
        self._rng = random.Random(seed)
        self._nodes: list[SimNode] = []
        self._queue: list[tuple[float, int, int, SimNode, _Frame]] = []
        # queued frames whose time has come, by (arbitration key, queueing order)
        self._ready: list[tuple[int, int, Any]] = []
        # (arrival, order, receivers, frame): one entry per frame, or per
        # receiver and copy when faults apply
        self._deliveries: list[tuple[float, int, tuple[SimNode, ...], _Frame]] = []
        # whole frames arrive in the order they were sent: no heap for them
        # (the frame slot holds a _Chunk for a run of a set's frames: _bulk_run)
        self._fifo: deque[tuple[float, int, tuple[SimNode, ...], Any]] = deque()
        self._order = 0
        self._free_at = 0.0
        self._stats = BusStats()
        # records transmitted again (SimNode.send_record), how many times since
        # their counts were last added to _stats (stats() does: _fold_resent)
        self._resent: dict[_Frame, int] = {}
        # frames of sets queued in bulk (SimNode.send_set), batches in time
        # order; the sets made on this bus (their counts: stats() adds them up)
        self._bulk: deque[_Batch] = deque()
        self._sets: list[_FrameSet] = []
        self._latencies: list[float] = []
        self._window_busy: dict[int, float] = {}
        self._listeners: list[Callable[[can.Message], object]] = []
        # positions for the radio range, read once per advance: per node, in
        # the order of _nodes (None: not read yet in this advance)
        self._where: list[Any] | None = None
        self._where_of: dict[int, Any] = {}
        # what a sender's frames reach in this advance: (receivers, out of range)
        self._reach: dict[SimNode, tuple[tuple[SimNode, ...], int]] = {}
        # receivers of a sender when positions do not matter
        self._everyone: dict[SimNode, tuple[SimNode, ...]] = {}
        # screening (SimNode.set_screen): per set of receivers, the nodes of
        # each check and the others; frames refused, by (nodes, reason)
        self._screening = False
        self._split: dict[tuple[SimNode, ...], tuple[tuple[Any, ...], tuple[SimNode, ...]]] = {}
        self._screened: dict[tuple[SimNode, ...], dict[str, int]] = {}

    @property
    def bitrate(self) -> float:
        """The nominal bit rate [bit/s], fixed for the bus's life (a frame record
        keeps its duration: ``_Frame.wire``)."""
        return self._bitrate

    @property
    def data_bitrate(self) -> float:
        """The CAN FD data phase's bit rate [bit/s], fixed likewise."""
        return self._data_bitrate

    @property
    def faults(self) -> Faults:
        """The per-delivery fault probabilities."""
        return self._faults

    @faults.setter
    def faults(self, faults: Faults) -> None:
        self._faults = faults
        self._faulty = bool(faults.loss or faults.delay or faults.duplicate or faults.corrupt)

    # ------------------------------------------------------------ nodes
    def channel(self, address: int | None = None, **kwargs: Any) -> SimNode:
        """A new node (a python-can bus) for the vehicle at ``address``."""
        return SimNode(self.name, simbus=self, address=address, **kwargs)

    def endpoint(self, address: int, codec: ModuleType,
                 reliability: Reliability | None = None, **kwargs: Any) -> CanEndpoint:
        """A runtime Endpoint for vehicle ``address`` on a new node of this bus
        (``kwargs``: :class:`CanEndpoint`'s ``security``, ``rate_limit``, ``log``)."""
        return CanEndpoint(self.channel(address), address, codec, reliability, **kwargs)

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
        self._where = None
        self._rescreen()

    def _detach(self, node: SimNode) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
            self._where = None
            self._rescreen()

    def _rescreen(self) -> None:
        """Forget what depends on the set of nodes and their screens."""
        self._everyone.clear()
        self._reach.clear()
        self._split.clear()
        self._screening = any(n._screen is not None for n in self._nodes)

    def _split_of(self, receivers: tuple[SimNode, ...]
                  ) -> tuple[tuple[Any, ...], tuple[SimNode, ...]]:
        """``((key, check, nodes, refused, check_many), ...), others`` of a set of receivers:
        ``refused`` counts by reason the frames refused for that check's nodes."""
        groups: dict[object, tuple[Any, Any, list[SimNode]]] = {}
        others = []
        for node in receivers:
            scr = node._screen
            if scr is None:
                others.append(node)
            else:
                groups.setdefault(scr[0], (scr[1], scr[3], []))[2].append(node)
        tally = self._screened
        split = (tuple((key, check, tuple(nodes), tally.setdefault(tuple(nodes), {}), many)
                       for key, (check, many, nodes) in groups.items()), tuple(others))
        if len(self._split) >= 4096:
            self._split.clear()
        self._split[receivers] = split
        return split

    def fold_screened(self) -> None:
        """Add the frames the screens refused to their nodes' counts."""
        for nodes, refused in self._screened.items():
            for reason, n in refused.items():
                for node in nodes:
                    counts = node._screen[2] if node._screen is not None else None
                    if counts is not None:
                        counts.frames_received += n
                        counts.dropped[reason] += n
            refused.clear()           # in place: the splits hold it

    def _enqueue(self, node: SimNode, timestamp: float, frame: _Frame) -> None:
        t = max(self.now, timestamp)
        self._order += 1
        # arbitration_key as one integer: base ID, then SRR/RTR, then the extension
        can_id = frame.can_id
        key = (can_id >> 18 << 19 | 1 << 18 | can_id & 0x3FFFF) if frame.ext else can_id << 19
        heapq.heappush(self._queue, (t, self._order, key, node, frame))

    # ------------------------------------------------------------ time
    def busy(self) -> bool:
        """Whether a frame is queued (one by one or in bulk) or on its way: if
        not, :meth:`advance` delivers nothing."""
        return bool(self._queue or self._ready or self._bulk or self._fifo or self._deliveries)

    def advance(self, until: float) -> None:
        """Run the bus to simulated time ``until``: transmit what starts by then
        and deliver, in time order, what has arrived by then.  Positions for the
        radio range are read once per call."""
        if not (self._queue or self._ready or self._bulk or self._fifo or self._deliveries):
            # nothing queued (one by one or in bulk) and nothing on its way: an
            # idle bus, as most of a fleet's are most periods
            self.now = max(self.now, until)
            return
        self._where = None
        self._where_of.clear()
        self._reach.clear()
        q = self._queue
        ready = self._ready
        bulk = self._bulk
        push, pop = heapq.heappush, heapq.heappop
        while q or ready or bulk:
            if bulk:
                # frames of a set queued in bulk: a run of them that go on the
                # bus alone at once; else the next ones as queue entries
                b = bulk[0]
                tb = b.times[b.head]
                if not ready and self._free_at <= tb and (not q or tb < q[0][0]):
                    if tb > until:
                        break
                    if self._bulk_run(b, until, q[0][0] if q else math.inf,
                                      bulk[1].times[0] if len(bulk) > 1 else math.inf):
                        if b.head == len(b.idx):
                            bulk.popleft()
                        continue
                start = self._free_at if ready else max(self._free_at,
                                                        min(tb, q[0][0]) if q else tb)
                if start > until:
                    break
                while bulk and bulk[0].times[bulk[0].head] <= start:
                    b = bulk[0]
                    push(q, b.entry())
                    if b.head == len(b.idx):
                        bulk.popleft()
            # frames ready before the bus frees up wait in ``ready`` (their
            # ready time is then at most ``_free_at``)
            start = self._free_at if ready else max(self._free_at, q[0][0])
            if start > until:
                break
            # arbitration among the frames ready at ``start``: the lowest
            # identifier, equal identifiers in queueing order
            if not ready and (len(q) < 2 or q[1][0] > start) and (len(q) < 3 or q[2][0] > start):
                self._transmit(start, pop(q))       # alone at ``start``: no arbitration
                continue
            while q and q[0][0] <= start:
                e = pop(q)
                push(ready, (e[2], e[1], e))
            self._transmit(start, pop(ready)[2])
        due = self._due(until)
        if not self._screening:
            for t, _, receivers, frame in due:
                if frame.__class__ is _Chunk:
                    entries = frame.entries()
                    for node in receivers:
                        node._rx.extend(entries)
                    continue
                entry = (t, frame)
                for node in receivers:
                    node._rx.append(entry)
            self.now = max(self.now, until)
            return
        # screened nodes: each frame checked once per check, on arrival; one
        # refused is counted for all its nodes at once and handed to none
        split_of, splits = self._split_of, self._split
        last: tuple[SimNode, ...] | None = None
        split: tuple[tuple[Any, ...], tuple[SimNode, ...]] = ((), ())
        for t, _, receivers, frame in due:
            entry = (t, frame)
            if receivers is not last:            # a sender's receivers: often the same tuple
                last = receivers
                got = splits.get(receivers)
                split = got if got is not None else split_of(receivers)
            if frame.__class__ is _Chunk:
                self._deliver_chunk(frame, split)
                continue
            for key, check, nodes, refused, _ in split[0]:
                memo = frame.decoded
                if memo is None or memo[0] is not key or memo[5] != t:
                    memo = frame.decoded = check(frame, t)
                why = memo[2]
                if why is None:
                    for node in nodes:
                        node._rx.append(entry)
                else:
                    refused[why] = refused.get(why, 0) + 1
            for node in split[1]:
                node._rx.append(entry)
        self.now = max(self.now, until)

    def _bulk_run(self, b: _Batch, until: float, queued: float, after: float) -> int:
        """Transmit the run of ``b``'s frames from its head that go on the bus
        alone, each at its own time: the bus free when it is ready (the one
        before has ended), no other frame ready by then (the next of the
        queue at ``queued``, of the next batch at ``after``), starting by
        ``until``.  What :meth:`_transmit` does for each, for all at once:
        the bus's time, latencies, load windows and counts, one FIFO entry
        for their deliveries.  Returns how many (0: the head is not alone,
        or faults are drawn per delivery: the caller takes it one by one)."""
        if self._faulty:
            return 0
        h = b.head
        tl = b.times
        n = len(tl)
        # ready before the queue's next (by ``until`` if that comes first)
        m = (bisect.bisect_left(tl, queued, h) if queued <= until
             else bisect.bisect_right(tl, until, h)) - h
        # the first that is ready before the one ahead of it has ended
        late = b.late
        j = bisect.bisect_left(late, h)
        k = late[j] + 1 - h if j < len(late) and late[j] < h + m - 1 else m
        following = tl[h + k] if h + k < n else after
        if following <= tl[h + k - 1]:              # ready with the last: arbitration
            k -= 1
        if k == 0:
            return 0
        stop = h + k
        E = b.ends[h:stop]
        last = E[-1]
        self._free_at = last
        self._latencies.extend(map(operator.sub, E, tl[h:stop]))
        # load windows: as _transmit, the window a frame starts in; all in one
        # (the common case) unless the first and the last start in different
        # ones or the last ends in the next (the others end before it starts)
        w = self.window_s
        busy = self._window_busy
        kw = int(tl[h] / w + 1e-12)
        if int(tl[stop - 1] / w + 1e-12) == kw and last <= (kw + 1) * w:
            # added in order, as one by one
            busy[kw] = functools.reduce(operator.add, b.dur[h:stop], busy.get(kw, 0.0))
        else:
            for t, end, d in zip(tl[h:stop], E, b.dur[h:stop]):
                kw = int(t / w + 1e-12)
                if end <= (kw + 1) * w:
                    busy[kw] = busy.get(kw, 0.0) + d
                    continue
                while t < end - 1e-15:
                    kw = math.floor(t / w + 1e-12)
                    seg_end = min(end, (kw + 1) * w)
                    busy[kw] = busy.get(kw, 0.0) + (seg_end - t)
                    t = seg_end
        idx = b.idx[h:stop]
        fset = b.fset
        fset.sent.append(idx)
        if len(fset.sent) >= 1024:
            fset.fold()
        if self._listeners:
            frames, name = fset.frames, self.name
            for t, i in zip(tl[h:stop], idx):
                logged = frames[i].message(t, name, False)
                for listener in self._listeners:
                    listener(logged)
        sender = fset.sender
        receivers = self._everyone.get(sender) if self.radio_range_m is None \
            or sender.address is None else None
        if receivers is None:
            receivers = self._receivers(sender)
            reach = self._reach.get(sender)
            if reach is not None:
                self._stats.out_of_range += reach[1] * (k - 1)
        self._stats.deliveries += len(receivers) * k
        self._fifo.append((last, self._order + 1, receivers, _Chunk(fset, idx, E, self._order + 1)))
        self._order += k
        b.head = h + k
        return k

    def _deliver_chunk(self, chunk: _Chunk,
                       split: tuple[tuple[Any, ...], tuple[SimNode, ...]]) -> None:
        """The deliveries of a run of a set's frames (:meth:`_bulk_run`) to their
        receivers, split by screen: what the per-frame delivery does for each."""
        entries = None
        for key, check, nodes, refused, many in split[0]:
            if many is not None:
                counts, passed = many(chunk.fset, chunk.idx, chunk.t)
                for why, n in counts.items():
                    refused[why] = refused.get(why, 0) + n
                if passed:
                    frames, idx, at = chunk.fset.frames, chunk.idx, chunk.t
                    got = [(at[p], frames[idx[p]]) for p in passed]
                    for node in nodes:
                        node._rx.extend(got)
                continue
            if entries is None:
                entries = chunk.entries()
            for entry in entries:
                t, frame = entry
                memo = frame.decoded
                if memo is None or memo[0] is not key or memo[5] != t:
                    memo = frame.decoded = check(frame, t)
                why = memo[2]
                if why is None:
                    for node in nodes:
                        node._rx.append(entry)
                else:
                    refused[why] = refused.get(why, 0) + 1
        if split[1]:
            if entries is None:
                entries = chunk.entries()
            for node in split[1]:
                node._rx.extend(entries)

    def _due(self, until: float) -> Iterable[tuple[float, int, tuple[SimNode, ...], _Frame]]:
        """The deliveries due by ``until``, in (time, order): those of whole
        frames come in transmission order (a FIFO), faulted copies from a heap."""
        fifo, heap = self._fifo, self._deliveries
        if not heap:
            # one frame on the wire at a time: the FIFO's arrival times never
            # fall, so what is due is all of it but the few at its end that are not
            if not fifo:
                return ()
            if fifo[-1][0] <= until:
                self._fifo = deque()
                return fifo
            later = []
            while fifo and fifo[-1][0] > until:
                e = fifo.pop()
                if e[3].__class__ is _Chunk:          # a run: some of it may have arrived
                    now, rest = e[3].split(until)
                    later.append(rest.fifo_entry(e[2]))  # type: ignore[union-attr]
                    if now is not None:
                        fifo.append(now.fifo_entry(e[2]))
                        break
                else:
                    later.append(e)
            self._fifo = deque(reversed(later))
            return fifo
        if any(e[3].__class__ is _Chunk for e in fifo):   # merged with faulted copies: one by one
            fifo = self._fifo = deque(
                x for e in fifo for x in ([e] if e[3].__class__ is not _Chunk else
                                          [(t, e[3].order + i, e[2], f) for i, (t, f)
                                           in enumerate(e[3].entries())]))
        out = []
        pop = heapq.heappop
        while True:
            a = fifo[0] if fifo else None
            b = heap[0] if heap else None
            if a is not None and a[0] <= until and (b is None or a[:2] < b[:2]):
                out.append(fifo.popleft())
            elif b is not None and b[0] <= until:
                out.append(pop(heap))
            else:
                return out

    def _all_receivers(self, sender: SimNode) -> tuple[SimNode, ...]:
        """Every node that takes frames, but the sender unless it receives its own."""
        got = self._everyone.get(sender)
        if got is None:
            own = sender.receive_own_messages
            got = self._everyone[sender] = tuple(n for n in self._nodes if n.receive
                                                 and (n is not sender or own))
        return got

    def _receivers(self, sender: SimNode) -> tuple[SimNode, ...]:
        """The nodes a frame of ``sender`` reaches (radio range from positions
        read once per advance, the range tested once per sender and advance);
        counts the others as out of range."""
        if self.radio_range_m is None or self.position is None or sender.address is None:
            return self._all_receivers(sender)
        got = self._reach.get(sender)
        if got is not None:
            self._stats.out_of_range += got[1]
            return got[0]
        nodes = self._nodes
        own = sender.receive_own_messages
        where = self._where
        if where is None:
            where = self._where = [self._pos(n.address) for n in nodes]
        src = self._pos(sender.address)
        if src is None:
            return self._all_receivers(sender)
        rng = self.radio_range_m
        out = []
        far = 0
        planar = isinstance(src, tuple)
        for node, p in zip(nodes, where):
            if not node.receive:
                continue
            if node is sender:
                if own:
                    out.append(node)
            elif p is None:
                out.append(node)
            elif planar and isinstance(p, tuple):
                if math.hypot(src[0] - p[0], src[1] - p[1]) <= rng:  # type: ignore[index]
                    out.append(node)
                else:
                    far += 1
            elif abs(float(src) - float(p)) <= rng:  # type: ignore[arg-type]
                out.append(node)
            else:
                far += 1
        self._stats.out_of_range += far
        reach = tuple(out)
        self._reach[sender] = (reach, far)
        return reach

    def _special(self, start: float, end: float, dur: float, bits: FrameBits, sender: SimNode,
                 frame: _Frame) -> None:
        """A remote or error frame: it takes the bus and reaches every node
        (no faults drawn: it carries no data to lose or corrupt)."""
        s = self._stats
        s.frames += 1
        s.bits += bits.total
        s.busy_s += dur
        if frame.error:
            s.error_frames += 1
        else:
            s.remote_frames += 1
        self._window_busy[math.floor(start / self.window_s + 1e-12)] = \
            self._window_busy.get(math.floor(start / self.window_s + 1e-12), 0.0) + dur
        if self._listeners:
            logged = frame.message(start, self.name, False)
            for listener in self._listeners:
                listener(logged)
        receivers = self._all_receivers(sender)
        self._order += 1
        self._fifo.append((end, self._order, receivers, frame))
        s.deliveries += len(receivers)

    def _pos(self, address: int | None) -> float | tuple[float, float] | None:
        if address is None or self.position is None:
            return None
        cache = self._where_of
        pos = cache.get(address)
        if pos is None:
            pos = cache[address] = self.position(address)
        return pos

    def _transmit(self, start: float,
                  entry: tuple[float, int, int, SimNode, _Frame]) -> None:
        ready_t, _, _, sender, frame = entry
        if frame.remote or frame.error:
            self._transmit_special(start, sender, frame)
            return
        can_id = frame.can_id
        data = frame.data
        s = self._stats
        wire = frame.wire
        if wire is not None:          # a record again: its counts are added up in stats()
            dur = wire[2]
            resent = self._resent
            resent[frame] = resent.get(frame, 0) + 1
        else:
            try:
                frame.wire = self._wire(frame)
            except ValueError:            # queued around send(): nothing a bus could carry
                s.malformed += 1
                return
            self._count(frame, 1)
            dur = frame.wire[2]
        end = start + dur
        self._free_at = end
        self._latencies.append(end - ready_t)
        w = self.window_s
        busy = self._window_busy
        k = int(start / w + 1e-12)              # floor: simulated time is never negative
        if end <= (k + 1) * w:                  # the common case: inside one window
            busy[k] = busy.get(k, 0.0) + dur
        else:
            t = start
            while t < end - 1e-15:
                k = math.floor(t / w + 1e-12)
                seg_end = min(end, (k + 1) * w)
                busy[k] = busy.get(k, 0.0) + (seg_end - t)
                t = seg_end
        if self._listeners:
            logged = frame.message(start, self.name, False)
            for listener in self._listeners:
                listener(logged)
        receivers = self._everyone.get(sender) if self.radio_range_m is None \
            or sender.address is None else None
        if receivers is None:
            receivers = self._receivers(sender)
        if not self._faulty:                     # the common case: no fault to draw
            self._order += 1
            self._fifo.append((end, self._order, receivers, frame))
            s.deliveries += len(receivers)
            return
        f = self.faults
        rng = self._rng
        for node in receivers:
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
                out = frame
                if f.corrupt and rng.random() < f.corrupt and data:
                    bit = rng.randrange(len(data) * 8)
                    bad = bytearray(data)
                    bad[bit // 8] ^= 1 << (bit % 8)
                    out = _Frame(sender, can_id, bytes(bad), frame.ext, frame.fd, frame.brs)
                    s.corrupted += 1
                self._order += 1
                heapq.heappush(self._deliveries, (at + i * dur, self._order, (node,), out))
                s.deliveries += 1

    def _wire(self, frame: _Frame) -> tuple[int, int, float]:
        """``(bits, stuff bits, seconds)`` of data frame ``frame`` on this bus
        (ValueError: nothing a bus could carry)."""
        nominal, fast, stuff = data_frame_bits(frame.can_id, frame.data, frame.ext, frame.fd,
                                               frame.brs)
        dur = nominal / self._bitrate + (
            fast / (self._data_bitrate if frame.brs else self._bitrate) if fast else 0.0)
        return nominal + fast, stuff, dur

    def _count(self, frame: _Frame, n: int) -> None:
        """Add ``n`` transmissions of data frame ``frame`` to the counts."""
        s = self._stats
        nbits, stuff, dur = frame.wire  # type: ignore[misc]
        can_id = frame.can_id
        s.frames += n
        s.bits += n * nbits
        s.stuff_bits += n * stuff
        s.busy_s += dur if n == 1 else n * dur
        by_id = s.frames_by_id
        by_id[can_id] = by_id.get(can_id, 0) + n
        if frame.ext and can_id & 0xFF != frame.sender.address:
            s.foreign_source += n      # the medium sees it; a receiver only sees the claim
            #                            (a node with no address has no source address of its own)

    def _transmit_special(self, start: float, sender: SimNode, frame: _Frame) -> None:
        """A remote or error frame: it takes the bus and reaches every node
        (no faults drawn: it carries no data to lose or corrupt)."""
        try:
            bits = any_frame_bits(frame.can_id & 0x1FFFFFFF, frame.data, frame.ext, False, False,
                                  frame.remote, frame.error, frame.dlc)
        except ValueError:
            self._stats.malformed += 1
            return
        dur = frame_time_s(bits, self.bitrate)
        end = start + dur
        self._free_at = end
        self._special(start, end, dur, bits, sender, frame)

    # ------------------------------------------------------------ report
    def stats(self) -> BusStats:
        """Counts so far (load over ``[0, now]``)."""
        s = self._stats
        for frame, n in self._resent.items():
            self._count(frame, n)
        self._resent.clear()
        for fset in self._sets:
            fset.fold()
            for i, n in fset.counts.items():
                self._count(fset.frames[i], n)
            fset.counts.clear()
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
