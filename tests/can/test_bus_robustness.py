"""The simulated bus never raises on a frame a python-can bus could carry
(issue 16): CAN FD frames of every length up to 64 (13 bytes is padded to 16
as SocketCAN does), remote frames, error frames, 11- and 29-bit IDs; the
endpoints count and drop what they cannot take, and the join still runs."""

from __future__ import annotations

import can
import pytest
from can_harness import platoon
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can.codegen import load_interface
from picc.can.frames import FD_LENGTHS, frame_bits, remote_frame_bits
from picc.can.simbus import SimBus
from picc.runtime.transport import Broadcast
from picc.runtime.values import Vid


@pytest.fixture(scope="module")
def codec():
    return load_interface(platoon(), "platoon")


frames = st.builds(
    lambda ext, can_id, fd, brs, n, remote, error, dlc: can.Message(
        arbitration_id=can_id & (0x1FFFFFFF if ext else 0x7FF), is_extended_id=ext,
        is_fd=fd and not remote, bitrate_switch=brs and fd and not remote,
        data=b"" if remote else bytes(range(n % (65 if fd else 9))), is_remote_frame=remote,
        is_error_frame=error and not remote, dlc=dlc if remote else None),
    st.booleans(), st.integers(0, 0x1FFFFFFF), st.booleans(), st.booleans(),
    st.integers(0, 64), st.booleans(), st.booleans(), st.integers(0, 8))


@settings(max_examples=300, deadline=None)
@given(st.lists(frames, min_size=1, max_size=12))
def test_any_frame_python_can_carries_is_taken_and_counted(codec, batch: list[can.Message]) -> None:
    bus = SimBus(500_000)
    ep = bus.endpoint(1, codec)
    rogue = bus.channel(None)
    for m in batch:
        rogue.send(m)
    bus.advance(1.0)
    ep.poll(1.0)
    st_ = bus.stats()
    assert st_.frames == len(batch) and st_.malformed == 0
    assert st_.error_frames == sum(m.is_error_frame for m in batch)
    assert st_.remote_frames == sum(m.is_remote_frame for m in batch)
    assert ep.stats.frames_received == len(batch)
    d = ep.stats.dropped
    assert d["error_frame"] == st_.error_frames and d["remote_frame"] == st_.remote_frames
    assert d["standard_id"] == sum(not m.is_extended_id and not m.is_error_frame
                                   and not m.is_remote_frame for m in batch)


@pytest.mark.parametrize("n", [9, 10, 11, 13, 15, 17, 33, 49, 63])
def test_fd_lengths_between_steps_are_padded_and_timed_as_sent(n: int) -> None:
    bus = SimBus(500_000)
    a, b = bus.channel(1), bus.channel(2)
    a.send(can.Message(arbitration_id=0x18F00001, data=bytes([0xA5] * n), is_fd=True,
                       bitrate_switch=True))
    bus.advance(1.0)
    got = b.recv()
    padded = next(x for x in FD_LENGTHS if x >= n)
    assert got is not None and bytes(got.data) == bytes([0xA5] * n) + bytes(padded - n)
    assert bus.stats().bits == frame_bits(0x18F00001, bytes(got.data), True, True, True).total


@pytest.mark.parametrize("msg", [
    can.Message(arbitration_id=0x1, data=bytes(9)),
    can.Message(arbitration_id=0x1, data=bytes(65), is_fd=True),
    can.Message(arbitration_id=0x800, is_extended_id=False),
    can.Message(arbitration_id=0x20000000),
])
def test_what_no_bus_carries_is_refused_at_send(msg: can.Message) -> None:
    bus = SimBus(500_000)
    with pytest.raises(can.CanOperationError):
        bus.channel(1).send(msg)
    bus.advance(1.0)
    assert bus.stats().frames == 0


def test_remote_and_error_frames_take_bus_time() -> None:
    bus = SimBus(500_000)
    a, b = bus.channel(1), bus.channel(2)
    a.send(can.Message(arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=4))
    a.send(can.Message(is_error_frame=True, arbitration_id=0))
    bus.advance(1.0)
    got = sorted([b.recv(), b.recv()], key=lambda m: m.is_error_frame)
    assert got[0].is_remote_frame and got[0].dlc == 4 and got[1].is_error_frame
    s = bus.stats()
    assert s.remote_frames == 1 and s.error_frames == 1
    assert s.bits == remote_frame_bits(0x123, False, 4).total + 23


def test_a_join_survives_a_stream_of_odd_frames(codec) -> None:
    """Frames of every kind between a broadcast and its receiver: the
    broadcast still arrives, the rest is counted."""
    bus = SimBus(500_000)
    a, b = bus.endpoint(1, codec), bus.endpoint(2, codec)
    rogue = bus.channel(None)
    for n in (13, 64, 20):
        rogue.send(can.Message(arbitration_id=0x0C41FF07, data=bytes(n), is_fd=True))
    rogue.send(can.Message(arbitration_id=0x0C41FF07, is_remote_frame=True))
    rogue.send(can.Message(is_error_frame=True, arbitration_id=0))
    rogue.send(can.Message(arbitration_id=0x41, is_extended_id=False, data=b"\x01"))
    a.send(Broadcast(1, (Vid(1),)), 0.0)
    bus.advance(0.5)
    got = b.poll(0.5)
    assert got == [Broadcast(1, (Vid(1),))]
    d = b.stats.dropped
    assert d["length"] == 3 and d["remote_frame"] == 1 and d["error_frame"] == 1 \
        and d["standard_id"] == 1
