"""The TCP-served bus (``picc hub`` + python-can interface ``picc-tcp``): frames
reach every other client and not the sender, CAN FD and flags survive, bytes
that are not frames are counted and dropped, and the CAN endpoint runs on it."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import can
import pytest

from picc.can.tcpbus import Decoder, Hub, encode, parse_channel


@pytest.fixture
def hub() -> Iterator[Hub]:
    h = Hub("127.0.0.1", 0)
    stop = threading.Event()
    th = threading.Thread(target=h.serve_forever, args=(stop.is_set, 0.02), daemon=True)
    th.start()
    yield h
    stop.set()
    th.join(timeout=5)
    assert not th.is_alive()


def _bus(h: Hub, **kw: object) -> can.BusABC:
    host, port = h.address
    return can.Bus(interface="picc-tcp", channel=f"{host}:{port}", **kw)


def _recv(bus: can.BusABC, n: int, timeout: float = 5.0) -> list[can.Message]:
    out: list[can.Message] = []
    end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        m = bus.recv(0.05)
        if m is not None:
            out.append(m)
    return out


def _wait_clients(h: Hub, n: int) -> None:
    end = time.monotonic() + 5
    while h.clients < n and time.monotonic() < end:
        time.sleep(0.01)
    assert h.clients == n


def test_frames_reach_every_other_client_in_order_and_not_the_sender(hub: Hub) -> None:
    a, b, c = _bus(hub), _bus(hub), _bus(hub)
    try:
        _wait_clients(hub, 3)
        sent = [can.Message(arbitration_id=0x18EF0102 + k, is_extended_id=True,
                            data=bytes([k, 2, 3])) for k in range(20)]
        sent.append(can.Message(arbitration_id=0x123, is_extended_id=False, data=b""))
        sent.append(can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, is_fd=True,
                                bitrate_switch=True, data=bytes(range(64))))
        for m in sent:
            a.send(m)
        for bus in (b, c):
            got = _recv(bus, len(sent))
            assert [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd,
                     m.bitrate_switch) for m in got] == \
                   [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_fd,
                     m.bitrate_switch) for m in sent]
            assert all(m.is_rx for m in got)
        assert a.recv(0.2) is None                     # no echo to the sender
        assert hub.stats.frames == len(sent) and hub.stats.deliveries == 2 * len(sent)
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_receive_own_messages_and_filters(hub: Hub) -> None:
    a, b = _bus(hub, receive_own_messages=True), _bus(hub)
    try:
        _wait_clients(hub, 2)
        b.set_filters([{"can_id": 0x200, "can_mask": 0x7FF, "extended": False}])
        a.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=b"\x01"))
        a.send(can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x02"))
        own = _recv(a, 2)
        assert [m.arbitration_id for m in own] == [0x100, 0x200]
        assert [m.arbitration_id for m in _recv(b, 1)] == [0x200]
        assert b.recv(0.1) is None
    finally:
        a.shutdown()
        b.shutdown()


def test_bytes_that_are_not_frames_are_counted_and_dropped(hub: Hub) -> None:
    """A client writing garbage, a bad length and unknown flags: the hub forwards
    only the frames around them; a reader resynchronises on the next frame."""
    b = _bus(hub)
    raw = socket.create_connection(hub.address)
    try:
        _wait_clients(hub, 2)
        good = can.Message(arbitration_id=0x18FF0001, is_extended_id=True, data=b"ok")
        junk = (b"\x00\x01garbage" + bytes([0xC5, 0, 65, 0, 0, 0, 1])     # length 65
                + bytes([0xC5, 0x80, 1, 0, 0, 0, 1, 9]))                     # unknown flag
        raw.sendall(encode(good) + junk + encode(good))
        got = _recv(b, 2)
        assert [bytes(m.data) for m in got] == [b"ok", b"ok"]
        assert b.recv(0.1) is None
    finally:
        raw.close()
        b.shutdown()
    dec = Decoder()
    frames = dec.feed(b"\xff\xfe" + encode(good) + b"\x00" + encode(good)[:5])
    assert len(frames) == 1 and dec.bad_records == 1      # one run of junk skipped
    assert len(dec.feed(encode(good)[5:])) == 1           # the cut record, completed
    assert dec.bad_records == 2                           # and the junk byte before it


def test_split_records_are_reassembled() -> None:
    msg = can.Message(arbitration_id=0x1F, is_extended_id=True, data=bytes(range(12)),
                      is_fd=True)
    rec = encode(msg)
    dec = Decoder()
    out = []
    for byte in rec * 3:
        out += dec.feed(bytes([byte]))
    assert [f[2] for f in out] == [bytes(range(12))] * 3 and dec.bad_records == 0


def test_channel_and_connection_errors_are_clear() -> None:
    assert parse_channel("127.0.0.1:5000") == ("127.0.0.1", 5000)
    assert parse_channel("5000") == ("127.0.0.1", 5000)
    assert parse_channel(":7") == ("127.0.0.1", 7)
    for bad in ("localhost:http", "127.0.0.1:0", "127.0.0.1:70000"):
        with pytest.raises(ValueError, match="picc-tcp channel"):
            parse_channel(bad)
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                             # nobody listens there now
    with pytest.raises(can.CanInitializationError, match="start one with `picc hub`"):
        can.Bus(interface="picc-tcp", channel=f"127.0.0.1:{port}")
    with pytest.raises(ValueError, match="do not fit"):
        encode(can.Message(arbitration_id=1, data=bytes(65), is_fd=True))


def test_a_hub_that_goes_away_makes_send_fail_cleanly(hub: Hub) -> None:
    a = _bus(hub)
    _wait_clients(hub, 1)
    hub.stop()
    deadline = time.monotonic() + 5
    while a.connected and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not a.connected
    with pytest.raises(can.CanOperationError):
        for _ in range(100):                          # the first writes may still be buffered
            a.send(can.Message(arbitration_id=1, data=b"x"))
    a.shutdown()


def test_can_endpoints_exchange_pi_messages_over_the_hub(hub: Hub) -> None:
    """The CAN layer's reliable streams and broadcasts, unchanged, across the hub."""
    from picc.can.endpoint import CanEndpoint
    from picc.diagnostics import Diagnostics, SourceMap
    from picc.runtime.transport import Broadcast, Offer
    from picc.runtime.values import Chan
    from picc.sim.compiled import load
    ctl = load("examples/platoon/platoon.pi", Diagnostics(), SourceMap())
    assert ctl is not None
    codec = ctl.codec
    a, b = _bus(hub), _bus(hub)
    try:
        _wait_clients(hub, 2)
        ea, eb = CanEndpoint(a, 1, codec), CanEndpoint(b, 2, codec)
        t0 = time.monotonic()
        ea.send(Offer(1, 2, 0, Chan(1, 1), (True,)), 0.0)
        ea.send(Broadcast(1, (Chan(1, 2),)), 0.0)
        got: list[object] = []
        while len(got) < 2 and time.monotonic() - t0 < 5:
            now = time.monotonic() - t0
            got += eb.poll(now)
            ea.poll(now)
            time.sleep(0.005)
        kinds = sorted(type(m).__name__ for m in got)
        assert kinds == ["Broadcast", "Offer"]
        time.sleep(0.05)
        ea.poll(time.monotonic() - t0)
        assert ea.stats.retransmissions == 0 and eb.stats.acks_sent == 1
    finally:
        a.shutdown()
        b.shutdown()
