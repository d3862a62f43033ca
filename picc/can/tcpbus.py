"""A CAN bus across processes over a local TCP socket: ``picc hub`` serves it,
``can.Bus(interface="picc-tcp", channel="127.0.0.1:29536")`` joins it.

The hub (:class:`Hub`) is the medium: every frame a client sends reaches every
other client, in the order the hub took them in, as on a CAN bus (the sender
does not get its own frame back unless it asked, ``receive_own_messages``).
It models no timing: no bitrate, no arbitration, no bus load — what it is
for is running several ``picc run`` processes against each other on one
machine (``docs/run.md``).  The hub binds to 127.0.0.1 unless told otherwise.

On the socket a frame is a 7-byte header and its data::

    magic 0xC5 | flags | length | arbitration id (4 bytes, big-endian) | data

flags: 1 extended id, 2 CAN FD, 4 bit-rate switch, 8 remote, 16 error frame.
A header with another magic byte, unknown flags or a length over 64 is not a
frame: the reader counts it (``bad_records``) and skips bytes until the next
magic byte; the hub does not forward it.  Nothing a peer writes can raise out
of the bus.
"""

from __future__ import annotations

import queue
import selectors
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

MAGIC = 0xC5
HEADER = struct.Struct("!BBBI")
EXT, FD, BRS, RTR, ERR = 1, 2, 4, 8, 16
KNOWN_FLAGS = EXT | FD | BRS | RTR | ERR
MAX_DATA = 64
DEFAULT_PORT = 29536


def encode(msg: can.Message) -> bytes:
    """The frame's record on the socket."""
    data = bytes(msg.data)
    if len(data) > MAX_DATA:
        raise ValueError(f"{len(data)} data bytes do not fit a CAN FD frame")
    flags = ((EXT if msg.is_extended_id else 0) | (FD if msg.is_fd else 0)
             | (BRS if msg.bitrate_switch else 0) | (RTR if msg.is_remote_frame else 0)
             | (ERR if msg.is_error_frame else 0))
    return HEADER.pack(MAGIC, flags, len(data), msg.arbitration_id & 0x1FFFFFFF) + data


class Decoder:
    """Cuts a byte stream into frame records; counts and skips what is not one."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad_records = 0

    def feed(self, chunk: bytes) -> list[tuple[int, int, bytes, bytes]]:
        """The complete records in ``chunk`` and what came before it:
        ``(flags, can_id, data, raw record)`` each."""
        buf = self.buf
        buf += chunk
        out = []
        while len(buf) >= HEADER.size:
            magic, flags, n, can_id = HEADER.unpack_from(buf)
            if magic != MAGIC or flags & ~KNOWN_FLAGS or n > MAX_DATA:
                self.bad_records += 1
                nxt = buf.find(bytes([MAGIC]), 1)
                del buf[: nxt if nxt > 0 else len(buf)]
                continue
            end = HEADER.size + n
            if len(buf) < end:
                break
            raw = bytes(buf[:end])
            out.append((flags, can_id, raw[HEADER.size:], raw))
            del buf[:end]
        return out


def _message(flags: int, can_id: int, data: bytes, channel: str) -> can.Message:
    return can.Message(timestamp=time.time(), arbitration_id=can_id,
                       is_extended_id=bool(flags & EXT), is_fd=bool(flags & FD),
                       bitrate_switch=bool(flags & BRS), is_remote_frame=bool(flags & RTR),
                       is_error_frame=bool(flags & ERR), data=data, is_rx=True, channel=channel)


def parse_channel(channel: object) -> tuple[str, int]:
    """``"host:port"`` (or ``":port"``, or a port number) as (host, port)."""
    text = str(channel) if channel is not None else f"127.0.0.1:{DEFAULT_PORT}"
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"picc-tcp channel {text!r}: expected HOST:PORT, such as "
                         f"127.0.0.1:{DEFAULT_PORT}") from None
    if not 0 < number < 65536:
        raise ValueError(f"picc-tcp channel {text!r}: port {number} is not in 1..65535")
    return host or "127.0.0.1", number


class TcpBus(can.BusABC):
    """A python-can bus on a :class:`Hub` (interface name ``picc-tcp``).

    ``channel`` is the hub's ``HOST:PORT``; ``bitrate`` is accepted and ignored
    (the hub has no timing).  A reader thread takes frames off the socket into a
    queue; :meth:`recv` never blocks longer than its timeout."""

    def __init__(self, channel: Any = None, can_filters: Any = None, *,
                 receive_own_messages: bool = False, connect_timeout_s: float = 5.0,
                 **kwargs: object) -> None:
        host, port = parse_channel(channel)
        self.channel_info = f"picc-tcp hub at {host}:{port}"
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as e:
            raise can.CanInitializationError(
                f"cannot reach a picc hub at {host}:{port}: {e.strerror or e} "
                "(start one with `picc hub`)") from None
        self._sock.settimeout(None)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        super().__init__(channel=f"{host}:{port}", can_filters=can_filters)
        self.receive_own_messages = receive_own_messages
        self._rx: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._decoder = Decoder()
        self._send_lock = threading.Lock()
        self._closed = False
        self.frames_sent = 0
        self.frames_received = 0
        self._reader = threading.Thread(target=self._read, name="picc-tcp-reader", daemon=True)
        self._reader.start()

    @property
    def bad_records(self) -> int:
        return self._decoder.bad_records

    def _read(self) -> None:
        name = str(self.channel_info)
        while not self._closed:
            try:
                chunk = self._sock.recv(65536)
            except OSError:
                break
            if not chunk:
                break
            for flags, can_id, data, _ in self._decoder.feed(chunk):
                self.frames_received += 1
                self._rx.put(_message(flags, can_id, data, name))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        record = encode(msg)
        try:
            with self._send_lock:
                self._sock.sendall(record)
        except OSError as e:
            raise can.CanOperationError(f"the picc hub connection failed: {e}") from None
        self.frames_sent += 1
        if self.receive_own_messages:
            own = _message(record[1], msg.arbitration_id, bytes(msg.data), str(self.channel_info))
            own.is_rx = False
            self._rx.put(own)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            if timeout is None:
                return self._rx.get(), False
            if timeout <= 0:
                return self._rx.get_nowait(), False
            return self._rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    @property
    def connected(self) -> bool:
        """False once the hub went away."""
        return self._reader.is_alive()

    def shutdown(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._sock.close()
            self._reader.join(timeout=1.0)
        super().shutdown()


@dataclass
class HubStats:
    clients_seen: int = 0
    frames: int = 0               # frames taken in
    deliveries: int = 0           # frames written to other clients
    bad_records: int = 0          # not frames: counted, not forwarded
    dropped_clients: int = 0      # clients that stopped reading (send timed out)


class Hub:
    """The medium: relays every frame from one client to all the others.

    ``serve_forever(stop)`` runs until ``stop()`` is true (checked every
    ``poll_s``).  ``port`` 0 picks a free port (read :attr:`address`)."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *,
                 send_timeout_s: float = 2.0) -> None:
        self._listen = socket.create_server((host, port), reuse_port=False)
        self._listen.setblocking(False)
        self.address: tuple[str, int] = self._listen.getsockname()[:2]
        self.send_timeout_s = send_timeout_s
        self.stats = HubStats()
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._listen, selectors.EVENT_READ, None)
        self._clients: dict[socket.socket, Decoder] = {}
        self._stopping = threading.Event()
        self._closed = False

    def stop(self) -> None:
        """Ask :meth:`serve_forever` (on another thread) to end and close."""
        self._stopping.set()

    def serve_forever(self, stop: Callable[[], bool] = lambda: False,
                      poll_s: float = 0.1) -> None:
        try:
            while not stop() and not self._stopping.is_set():
                for key, _ in self._sel.select(timeout=poll_s):
                    if key.fileobj is self._listen:
                        self._accept()
                    else:
                        self._relay(key.fileobj)  # type: ignore[arg-type]
        finally:
            self.close()

    def _accept(self) -> None:
        try:
            conn, _ = self._listen.accept()
        except OSError:
            return
        conn.setblocking(True)
        conn.settimeout(self.send_timeout_s)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._clients[conn] = Decoder()
        self._sel.register(conn, selectors.EVENT_READ, None)
        self.stats.clients_seen += 1

    def _drop(self, conn: socket.socket) -> None:
        dec = self._clients.pop(conn, None)
        if dec is not None:
            self.stats.bad_records += dec.bad_records
            self._sel.unregister(conn)
        conn.close()

    def _relay(self, conn: socket.socket) -> None:
        try:
            chunk = conn.recv(65536)
        except OSError:
            chunk = b""
        if not chunk:
            self._drop(conn)
            return
        records = self._clients[conn].feed(chunk)
        if not records:
            return
        payload = b"".join(raw for _, _, _, raw in records)
        self.stats.frames += len(records)
        for other in list(self._clients):
            if other is conn:
                continue
            try:
                other.sendall(payload)
                self.stats.deliveries += len(records)
            except OSError:              # it stopped reading, or went away
                self.stats.dropped_clients += 1
                self._drop(other)

    @property
    def clients(self) -> int:
        return len(self._clients)

    def close(self) -> None:
        """Close every connection and the listening socket (in the serving thread,
        or when it is not serving)."""
        if self._closed:
            return
        self._closed = True
        for conn in list(self._clients):
            self._drop(conn)
        try:
            self._sel.unregister(self._listen)
        except (KeyError, ValueError):
            pass
        self._listen.close()
        self._sel.close()
