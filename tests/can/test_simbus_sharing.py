"""The simulated bus shares one frame record among its receivers: endpoints
decode each frame once per bus, python-can callers still get fresh messages
of their own, and the arbitration order is the lowest identifier first."""

from __future__ import annotations

import types

import can
import pytest

from picc.can.codegen import load_interface
from picc.can.simbus import Faults, SimBus
from picc.runtime import Vid
from picc.runtime.transport import Broadcast
from tests.can.can_harness import platoon

CODEC = load_interface(platoon(), "platoon")


def counting_codec() -> tuple[types.ModuleType, list[int]]:
    """CODEC with decode_frame counting its calls."""
    calls: list[int] = []
    mod = types.ModuleType("counted")
    mod.__dict__.update(CODEC.__dict__)

    def decode_frame(can_id: int, data: bytes) -> object:
        calls.append(can_id)
        return CODEC.decode_frame(can_id, data)
    mod.decode_frame = decode_frame  # type: ignore[attr-defined]
    return mod, calls


@pytest.mark.parametrize("receivers", [1, 4, 12])
def test_a_broadcast_is_decoded_once_for_all_its_receivers(receivers: int) -> None:
    codec, calls = counting_codec()
    bus = SimBus(500_000)
    sender = bus.endpoint(1, codec)
    eps = [bus.endpoint(a, codec) for a in range(2, 2 + receivers)]
    sender.send(Broadcast(1, (Vid(1),)), 0.0)
    bus.advance(0.1)
    got = [ep.poll(0.1) for ep in eps]
    assert all(list(g) == [Broadcast(1, (Vid(1),))] for g in got)
    assert len(calls) == 1


def test_a_bad_frame_is_decoded_once_and_counted_by_every_receiver() -> None:
    codec, calls = counting_codec()
    bus = SimBus(500_000)
    eps = [bus.endpoint(a, codec) for a in range(2, 6)]
    raw = bus.channel(1)
    can_id, data = CODEC.encode_bcast(1, 0, (Vid(1),))
    raw.send(can.Message(arbitration_id=can_id, is_extended_id=True,
                         data=bytes([data[0] ^ 0xFF]) + data[1:]))
    bus.advance(0.1)
    for ep in eps:
        assert ep.poll(0.1) == ()
        assert ep.stats.dropped["crc"] == 1
    assert len(calls) == 1


def test_each_corrupted_copy_is_a_frame_of_its_own() -> None:
    codec, calls = counting_codec()
    bus = SimBus(500_000, faults=Faults(corrupt=1.0), seed=3)
    sender = bus.endpoint(1, codec)
    eps = [bus.endpoint(a, codec) for a in range(2, 6)]
    sender.send(Broadcast(1, (Vid(1),)), 0.0)
    bus.advance(0.1)
    for ep in eps:
        ep.poll(0.1)
    assert len(calls) == 4                       # one decode per corrupted copy
    assert bus.stats().corrupted == 4


def test_python_can_receivers_get_fresh_messages_of_their_own() -> None:
    bus = SimBus(500_000)
    a, b, c = bus.channel(1), bus.channel(2), bus.channel(3)
    sent = can.Message(arbitration_id=0x18FF0001, is_extended_id=True, data=b"\x01\x02")
    a.send(sent)
    sent.data[0] = 0x7F                          # the bus copied it when queued
    bus.advance(0.1)
    mb, mc = b.recv(0), c.recv(0)
    assert mb is not None and mc is not None and mb is not mc
    assert bytes(mb.data) == bytes(mc.data) == b"\x01\x02"
    mb.data[0] = 0xEE                            # one receiver's message is its own
    assert bytes(mc.data) == b"\x01\x02"
    assert mb.is_rx and mb.channel == bus.name and mb.timestamp > 0
    assert a.recv(0) is None                     # no own messages unless asked for


def test_an_endpoint_on_a_filtered_node_sees_only_what_the_filters_pass() -> None:
    bus = SimBus(500_000)
    sender = bus.endpoint(1, CODEC)
    node = bus.channel(2)
    node.set_filters([{"can_id": 0x1, "can_mask": 0x1FFFFFFF, "extended": True}])
    from picc.can.endpoint import CanEndpoint
    ep = CanEndpoint(node, 2, CODEC)
    sender.send(Broadcast(1, (Vid(1),)), 0.0)
    bus.advance(0.1)
    assert ep.poll(0.1) == () and ep.stats.frames_received == 0


def test_arbitration_lowest_identifier_first_then_queueing_order() -> None:
    bus = SimBus(500_000)
    tx, rx = bus.channel(1), bus.channel(2)
    ids = [0x300, 0x100, 0x200, 0x100, 0x050]
    for k, i in enumerate(ids):
        tx.send(can.Message(arbitration_id=i, is_extended_id=False, data=bytes([k])))
    bus.advance(1.0)
    got = []
    while (m := rx.recv(0)) is not None:
        got.append((m.arbitration_id, m.data[0]))
    # all five were ready at 0: lowest ID first, the two 0x100 in queueing order
    assert got == [(0x050, 4), (0x100, 1), (0x100, 3), (0x200, 2), (0x300, 0)]


def test_a_frame_queued_while_the_bus_is_busy_waits_for_arbitration() -> None:
    bus = SimBus(500_000)
    tx, rx = bus.channel(1), bus.channel(2)
    tx.send(can.Message(timestamp=0.0, arbitration_id=0x400, is_extended_id=False,
                        data=bytes(8)))
    # queued during the first frame: the later, lower ID wins over the earlier 0x300
    tx.send(can.Message(timestamp=0.0001, arbitration_id=0x300, is_extended_id=False,
                        data=b"\x00"))
    tx.send(can.Message(timestamp=0.0001, arbitration_id=0x010, is_extended_id=False,
                        data=b"\x01"))
    bus.advance(1.0)
    got = [rx.recv(0).arbitration_id for _ in range(3)]  # type: ignore[union-attr]
    assert got == [0x400, 0x010, 0x300]


@pytest.mark.parametrize("before", [True, False])
def test_a_filtered_endpoint_counts_no_refused_frame_its_filters_exclude(before: bool) -> None:
    bus = SimBus(500_000)
    only_0x1 = [{"can_id": 0x1, "can_mask": 0x1FFFFFFF, "extended": True}]
    node = bus.channel(2, can_filters=only_0x1 if before else None)
    from picc.can.endpoint import CanEndpoint
    ep = CanEndpoint(node, 2, CODEC)
    if not before:
        node.set_filters(only_0x1)
    raw = bus.channel(1)
    can_id, data = CODEC.encode_bcast(1, 0, (Vid(1),))
    raw.send(can.Message(arbitration_id=can_id, is_extended_id=True,   # a CRC the check refuses
                         data=bytes([data[0] ^ 0xFF]) + data[1:]))
    bus.advance(0.1)
    assert ep.poll(0.1) == ()
    assert ep.stats.frames_received == 0 and not ep.stats.dropped


@pytest.mark.parametrize("data, fd", [(b"\x01\x02\x03", False), (bytes(8), False),
                                      (b"\xff" * 8, False), (bytes(range(13)), True),
                                      (b"\x00\xff" * 32, True)])
def test_a_record_queued_again_is_a_new_frame_timed_as_one(data: bytes, fd: bool) -> None:
    # the same frame sent as new frames and as one record queued three times:
    # the same deliveries, bytes, arrival times and statistics
    got = []
    for again in (False, True):
        bus = SimBus(500_000)
        tx, rx = bus.channel(1), bus.channel(2)
        record = tx.frame(0x0C41FF01, data, fd, fd)
        for t in (0.0, 0.0, 0.01):
            if again:
                tx.send_record(record, t)
            else:
                tx.send_frame(0x0C41FF01, data, t, fd, fd)
        bus.advance(1.0)
        msgs = []
        while (m := rx.recv(0)) is not None:
            msgs.append((m.timestamp, bytes(m.data), m.is_fd, m.dlc))
        stats = bus.stats()
        got.append((msgs, stats.frames, stats.bits, stats.stuff_bits, stats.latency_max_s,
                    stats.frames_by_id, stats.busy_s))
    # the busy time of a record's repeats is added up at the end: the same to rounding
    assert got[0][:-1] == got[1][:-1] and got[0][-1] == pytest.approx(got[1][-1], rel=1e-12)
    assert len(got[0][0]) == 3 and got[0][0][0][0] < got[0][0][1][0]   # one after the other
    assert all(len(d) == (16 if len(data) == 13 else len(data)) for _, d, _, _ in got[0][0])


def test_a_record_is_queued_by_its_own_node_and_fits_a_bus() -> None:
    bus = SimBus(500_000)
    a, b = bus.channel(1), bus.channel(2)
    with pytest.raises(ValueError, match="node that made it"):
        b.send_record(a.frame(0x18FF0001, b"\x01"), 0.0)
    with pytest.raises(can.CanOperationError):
        a.frame(0x18FF0001, bytes(9))                    # classic: 8 bytes at most
    with pytest.raises(can.CanOperationError):
        a.frame(0x18FF0001, bytes(65), fd=True)
    with pytest.raises(can.CanOperationError):
        a.frame(0x800, b"", extended=False)               # beyond 11 bits
    assert a.frame(0x18FF0001, bytes(13), fd=True).data == bytes(16)   # padded as sent


def test_in_one_advance_a_senders_frames_reach_the_same_nodes_and_each_is_counted() -> None:
    where = {1: 0.0, 2: 50.0, 3: 150.0, 4: -90.0}
    read: list[int] = []

    def position(a: int) -> float:
        read.append(a)
        return where[a]
    bus = SimBus(500_000, radio_range_m=100.0, position=position)
    nodes = {a: bus.channel(a) for a in where}

    def send(a: int, k: int) -> None:
        nodes[a].send(can.Message(arbitration_id=0x18FF0000 | a, is_extended_id=True,
                                  data=bytes([k])))

    def heard(a: int) -> list[tuple[int, int]]:
        out = []
        while (m := nodes[a].recv(0)) is not None:
            out.append((m.arbitration_id & 0xFF, m.data[0]))
        return out
    for k in range(3):
        send(1, k)
        send(3, k)
    bus.advance(0.1)
    assert sorted(read) == [1, 2, 3, 4]                  # each position read once
    # all ready at once: the lower identifier (source 1) wins arbitration each time
    assert heard(2) == [(1, 0), (1, 1), (1, 2), (3, 0), (3, 1), (3, 2)]
    assert heard(4) == [(1, 0), (1, 1), (1, 2)]          # 3 is 240 m away
    assert heard(1) == [] and heard(3) == []             # 150 m apart
    assert bus.stats().out_of_range == 3 * 1 + 3 * 2     # every frame counted
    where[3] = 60.0                                      # moved: the next advance sees it
    send(1, 9)
    bus.advance(0.2)
    assert heard(3) == [(1, 9)] and heard(2) == [(1, 9)] and heard(4) == [(1, 9)]
    assert bus.stats().out_of_range == 9


@pytest.mark.parametrize("faults", [Faults(), Faults(delay=0.5, delay_s=0.3),
                                    Faults(duplicate=0.5, loss=0.2)],
                         ids=["clean", "delayed", "duplicated-lost"])
@pytest.mark.parametrize("seed", [1, 2])
def test_an_advance_of_a_bus_that_is_not_busy_delivers_nothing(faults: Faults,
                                                              seed: int) -> None:
    """What the simulator's loop relies on to leave idle vehicles unvisited
    (SimBus.busy): frames one by one, in bulk and future-timed, advances of
    every length; a bus busy until its last delivery is made."""
    import random
    rnd = random.Random(seed)
    bus = SimBus(500_000, seed=seed, faults=faults)
    nodes = [bus.channel(a) for a in range(1, 5)]
    sets = [n.frame_set([n.frame(0x18FF0000 | a, bytes([a, k])) for k in range(4)])
            for a, n in enumerate(nodes, 1)]
    t = 0.0
    quiet_advances = 0
    for _ in range(800):
        r = rnd.random()
        a = rnd.randrange(4)
        if r < 0.1:
            nodes[a].send(can.Message(arbitration_id=0x18FE0000 | a, is_extended_id=True,
                                      data=bytes([a]), timestamp=t + rnd.choice([0.0, 0.05])))
        elif r < 0.2:
            k = rnd.randrange(1, 4)
            nodes[a].send_set(sets[a], list(range(k)), [t + 0.001 * i for i in range(k)])
        busy = bus.busy()
        before = [n.pending() for n in nodes]
        t += rnd.choice([0.0001, 0.0005, 0.002, 0.01, 0.1])
        bus.advance(t)
        if not busy:
            quiet_advances += 1
            assert [n.pending() for n in nodes] == before
        if rnd.random() < 0.5:
            while nodes[a].recv(0) is not None:
                pass
    assert quiet_advances > 100
    bus.advance(t + 10.0)
    assert not bus.busy()
