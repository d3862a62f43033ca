"""Frame lengths with bit stuffing, arbitration and bus load, against frames
worked out by hand."""

from __future__ import annotations

import random

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from picc.can.frames import (
    FD_LENGTHS,
    arbitration_winner,
    crc15,
    crc15_int,
    frame_bits,
    frame_bits_fd_reference,
    frame_bits_reference,
    frame_time_s,
    header_bits,
    stuff_count,
    stuff_count_int,
    unstuffed_bits,
    worst_case_bits,
)
from picc.can.simbus import SimBus

# Frame A: 11-bit ID 0x000, DLC 8, eight 0x00 bytes.
#   SOF 0 | ID 00000000000 | RTR 0 | IDE 0 | r0 0   -> 15 dominant bits:
#     stuff after bits 5, 10, 15 (each stuff bit is a 1 and starts a new run) = 3
#   DLC 1000: the '1' follows the last stuff bit (run of two 1s), then '000'
#   data 64 zeros: with DLC's 000 that is a run of 67 zeros -> 67 // 5 = 13 stuff
#     bits, the last after zero 65, leaving a run of 2 zeros
#   CRC-15 of those 83 bits = 0x145B = 001010001011011: it starts 00 (run 2+2 = 4,
#     then a 1), and has no run of five afterwards -> 0 stuff bits
#   stuff bits 3 + 13 + 0 = 16; unstuffed 47 + 8*8 = 111; total 127 bits.
FRAME_A_BITS = 127

# Frame B: 29-bit ID 0x1FFFFFFF, DLC 0.
#   SOF 0 | base ID 11 ones | SRR 1 | IDE 1 | ID ext 18 ones -> 31 recessive bits:
#     stuff after ones 5, 10, 15, 20, 25, 30 = 6 (each a 0); one 1 left after the last
#   RTR 0 | r1 0 | r0 0 | DLC 0000 -> 7 zeros after that 1: stuff after the 5th = 1,
#     leaving a run of 2 zeros
#   CRC-15 of those 39 bits = 0x1C88 = 001110010001000: starts 00 (run 4, then 1),
#     longest run afterwards is 3 -> 0 stuff bits
#   stuff bits 6 + 1 = 7; unstuffed 67; total 74 bits.
FRAME_B_BITS = 74


def test_hand_worked_frame_a() -> None:
    head = header_bits(0x000, False, 8)
    assert crc15(head + [0] * 64) == 0x145B
    bits = frame_bits(0x000, bytes(8), extended=False)
    assert bits.stuff == 16
    assert bits.total == FRAME_A_BITS


def test_hand_worked_frame_b() -> None:
    assert crc15(header_bits(0x1FFFFFFF, True, 0)) == 0x1C88
    bits = frame_bits(0x1FFFFFFF, b"", extended=True)
    assert bits.stuff == 7
    assert bits.total == FRAME_B_BITS


def test_stuffing_rule_on_short_sequences() -> None:
    assert stuff_count([0] * 4) == 0
    assert stuff_count([0] * 5) == 1
    assert stuff_count([0] * 10) == 2          # the stuff bit restarts the count
    assert stuff_count([0] * 5 + [1] * 3) == 1
    assert stuff_count([0] * 5 + [1] * 4) == 2  # the stuff '1' and four 1s make five


@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans())
def test_fast_frame_length_equals_the_bit_by_bit_one(can_id: int, data: bytes,
                                                      extended: bool) -> None:
    can_id = can_id if extended else can_id & 0x7FF
    assert frame_bits(can_id, data, extended) == frame_bits_reference(can_id, data, extended)


@given(st.integers(0, 0x1FFFFFFF), st.sampled_from(FD_LENGTHS), st.booleans(), st.booleans(),
       st.randoms(use_true_random=False))
def test_fast_fd_frame_length_equals_the_bit_by_bit_one(can_id: int, n: int, extended: bool,
                                                         brs: bool, rnd: random.Random) -> None:
    can_id = can_id if extended else can_id & 0x7FF
    data = rnd.choice([bytes(n), b"\xff" * n, rnd.randbytes(n)])
    assert frame_bits(can_id, data, extended, True, brs) \
        == frame_bits_fd_reference(can_id, data, extended, brs)


@given(st.lists(st.integers(0, 1), max_size=200))
def test_integer_crc_and_stuffing_equal_the_list_ones(bits: list[int]) -> None:
    value = int("".join(map(str, bits)) or "0", 2)
    assert crc15_int(value, len(bits)) == crc15(bits)
    assert stuff_count_int(value, len(bits)) == stuff_count(bits)


def test_reference_formulas() -> None:
    # docs/sources.md, "CAN frame physics": 47 + 8n / 67 + 8n unstuffed, 135 / 160 worst case at n = 8
    assert unstuffed_bits(8, extended=False) == 111 and unstuffed_bits(8) == 131
    assert worst_case_bits(8, extended=False) == 135 and worst_case_bits(8) == 160


@given(st.integers(0, 0x1FFFFFFF), st.binary(min_size=0, max_size=8))
def test_concrete_frames_lie_between_unstuffed_and_worst_case(can_id: int, data: bytes) -> None:
    bits = frame_bits(can_id, data)
    assert unstuffed_bits(len(data)) <= bits.total <= worst_case_bits(len(data))
    std = frame_bits(can_id & 0x7FF, data, extended=False)
    assert unstuffed_bits(len(data), False) <= std.total <= worst_case_bits(len(data), False)


def test_fd_frame_has_a_data_phase() -> None:
    bits = frame_bits(0x08220102, bytes(12), fd=True, brs=True)
    assert bits.data > 12 * 8 and bits.nominal < 60
    t = frame_time_s(bits, 500_000, 2_000_000)
    assert t == pytest.approx(bits.nominal / 500_000 + bits.data / 2_000_000)
    with pytest.raises(ValueError):
        frame_bits(0x1, bytes(9))


def test_arbitration_lowest_id_and_standard_before_extended() -> None:
    assert arbitration_winner([(0x18FF0001, True), (0x04100203, True), (0x08200102, True)]) == 1
    # equal base ID 0x001: the standard frame's dominant RTR beats the SRR bit
    assert arbitration_winner([(0x001 << 18, True), (0x001, False)]) == 1
    # a 29-bit frame whose base ID is lower wins over a higher 11-bit ID
    assert arbitration_winner([(0x002, False), (0x001 << 18 | 0x3FFFF, True)]) == 1


def test_simulated_bus_arbitrates_and_times_hand_worked_frames() -> None:
    bus = SimBus(500_000, window_s=0.01)
    a, b, c, rx = (bus.channel(i) for i in (1, 2, 3, 9))
    # queued at the same time; frame B (29-bit, base ID 0x7FF) loses to A (0x000)
    # and to C (11-bit 0x100); C is frame A's layout with ID 0x100.
    b.send(can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=b""))
    c.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(8)))
    a.send(can.Message(arbitration_id=0x000, is_extended_id=False, data=bytes(8)))
    bus.advance(0.01)
    got = [rx.recv(0) for _ in range(3)]
    assert rx.recv(0) is None
    assert [(m.arbitration_id, m.is_extended_id) for m in got] == [
        (0x000, False), (0x100, False), (0x1FFFFFFF, True)]
    c_bits = frame_bits(0x100, bytes(8), extended=False).total
    t1 = FRAME_A_BITS / 500_000
    t2 = t1 + c_bits / 500_000
    t3 = t2 + FRAME_B_BITS / 500_000
    assert [m.timestamp for m in got] == pytest.approx([t1, t2, t3])
    s = bus.stats()
    assert s.frames == 3 and s.bits == FRAME_A_BITS + c_bits + FRAME_B_BITS
    assert s.max_window_load == pytest.approx(s.bits / 500_000 / 0.01)
    assert s.load == pytest.approx(s.bits / 500_000 / 0.01)
    # the last frame waited for the two ahead of it
    assert s.latency_max_s == pytest.approx(t3)
    bus.close()


def test_bus_load_of_a_periodic_frame() -> None:
    # frame A every 10 ms for 1 s at 500 kbit/s: 100 * 127 bits / 500 kbit = 2.54 %
    bus = SimBus(500_000)
    tx = bus.channel(1)
    bus.channel(2)
    for k in range(100):
        tx.send(can.Message(timestamp=k * 0.01, arbitration_id=0, is_extended_id=False,
                            data=bytes(8)))
    bus.advance(1.0)
    s = bus.stats()
    assert s.frames == 100
    assert s.load == pytest.approx(100 * FRAME_A_BITS / 500_000)
    assert max(bus.window_loads()) == pytest.approx(10 * FRAME_A_BITS / 500_000 / 0.1)
    bus.close()
