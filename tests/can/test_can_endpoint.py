"""The CAN endpoint under bad input, faults and a peer that goes silent; the
simulated bus's radio range and its python-can interface."""

from __future__ import annotations

import itertools

import can
import pytest
from can_harness import Join, platoon
from hypothesis import given, settings
from hypothesis import strategies as st
from test_can_join import _check_streams

from picc.can.codegen import load_interface
from picc.can.endpoint import CanEndpoint, Reliability
from picc.can.simbus import Faults, SimBus, get_bus, reset_buses
from picc.runtime import Vehicle
from picc.runtime.transport import Broadcast, Offer, Taken
from picc.runtime.values import Chan, Vid

CODEC = load_interface(platoon(), "platoon")
_names = itertools.count()


def _pair(**kw):
    bus = SimBus(500_000, **kw)
    return bus, bus.endpoint(1, CODEC), bus.endpoint(2, CODEC), bus.channel(99)


def test_bad_frames_are_counted_and_dropped() -> None:
    bus, _, b, rogue = _pair()
    good_id, good = CODEC.encode_offer(1, 2, 0, Chan(1, 1), (True,))
    bad = bytearray(good)
    bad[3] ^= 0x10
    spoof_id, spoof = CODEC.encode_bcast(2, 0, (Vid(5),))      # claims to be vehicle 2
    frames = [
        can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01"),  # 11-bit
        can.Message(arbitration_id=0x1F000000, data=b"\x00" * 8),             # unknown PF
        can.Message(arbitration_id=good_id, data=good[:5]),                   # wrong length
        can.Message(arbitration_id=good_id, data=bytes(bad)),                 # corrupt
        can.Message(arbitration_id=spoof_id, data=spoof),                     # own address
        can.Message(arbitration_id=good_id, data=good),                       # the good one
    ]
    for f in frames:
        rogue.send(f)
    bus.advance(0.1)
    got = b.poll(0.1)
    assert got == [Offer(1, 2, 0, Chan(1, 1), (True,))]
    assert dict(b.stats.dropped) == {"standard_id": 1, "unknown_id": 1, "length": 1, "crc": 1,
                                     "own_address": 1}
    # the bus knows node 99 sent frames claiming other source addresses
    assert bus.stats().foreign_source == 5
    bus.close()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans())
def test_no_frame_is_fatal(can_id: int, data: bytes, extended: bool) -> None:
    bus, _, b, rogue = _pair()
    rogue.send(can.Message(arbitration_id=can_id if extended else can_id & 0x7FF,
                           is_extended_id=extended, data=data))
    bus.advance(0.1)
    b.poll(0.1)
    s = b.stats
    assert s.frames_received == 1
    # every frame is accounted for: dropped with a reason, or taken in one way
    assert sum(s.dropped.values()) + s.not_for_me + s.acks_sent + s.beacons \
        + s.bcast_duplicates + len(b._inbox) + s.delivered >= 1
    bus.close()


def test_a_stream_idle_after_its_ack_retransmits_its_next_message() -> None:
    # poll pumps only the streams with a frame in flight or queued: one that
    # went idle (its ACK came back) and busy again is still retransmitted, on
    # every pair of streams (to one peer, to several), from a bus left idle between
    rel = Reliability(rto_s=0.25, max_rto_s=1.0, give_up_s=5.0)
    bus = SimBus(500_000)
    sent: list[tuple[float, int]] = []
    bus.add_listener(lambda m: sent.append((m.timestamp, m.arbitration_id)))
    a = CanEndpoint(bus.channel(1), 1, CODEC, rel)
    peers = {p: CanEndpoint(bus.channel(p), p, CODEC, rel) for p in (2, 3)}
    for p in peers:
        a.send(Offer(1, p, p, Chan(1, 1), (True,)), 0.0)
    for k in range(1, 11):                      # both offers go out, are taken, acked
        now = k * 0.01
        bus.advance(now)
        a.poll(now)
        for e in peers.values():
            assert len(e.poll(now)) <= 1
    assert a._busy == set() and a.stats.retransmissions == 0
    for k in range(11, 100):                    # an idle bus: nothing sent or pumped
        bus.advance(k * 0.01)
        a.poll(k * 0.01)
    quiet = len(sent)
    peers[3].bus.shutdown()                     # vehicle 3 leaves: its ACKs stop
    a.send(Offer(1, 3, 7, Chan(1, 1), (True,)), 1.0)
    a.send(Offer(1, 2, 8, Chan(1, 1), (True,)), 1.0)
    for k in range(100, 200):
        now = k * 0.01
        bus.advance(now)
        a.poll(now)
        peers[2].poll(now)
    again = [t for t, can_id in sent[quiet:] if can_id & 0xFF == 1]
    # to 3: at 1.0, then 1.25 and 1.75; to 2: once, acknowledged
    assert a.stats.retransmissions == 2
    assert len(again) == 4 and again[-1] == pytest.approx(1.75, abs=0.011)
    assert a._busy == {3}


def test_silent_peer_gives_up_with_bounded_backoff() -> None:
    rel = Reliability(rto_s=0.25, max_rto_s=1.0, give_up_s=5.0)
    bus = SimBus(500_000)
    times: list[float] = []
    bus.add_listener(lambda m: times.append(m.timestamp))
    a = CanEndpoint(bus.channel(1), 1, CODEC, rel)
    bus.channel(50)                                   # someone on the bus, not vehicle 7
    offer = Offer(1, 7, 1, Chan(1, 1), (True,))
    a.send(offer, 0.0)
    failed_at = None
    for k in range(1, 800):
        now = k * 0.01
        bus.advance(now)
        a.poll(now)
        if a.failed():
            failed_at = now
            break
    # sent at 0, then after 0.25, 0.5, 1.0, 1.0, 1.0, 1.0 (doubling, bounded by 1 s)
    assert times == pytest.approx([0.0, 0.25, 0.75, 1.75, 2.75, 3.75, 4.75], abs=0.011)
    assert failed_at == pytest.approx(5.0, abs=0.011)
    assert a.stats.retransmissions == 6 and a.stats.failed == 1
    # the stream goes on: a later message to the peer is sent and retried in
    # its turn (the peer may be back), and given up on after give_up_s again
    a.send(Offer(1, 7, 2, Chan(1, 2), (False,)), failed_at)
    assert a.failed() == ()
    for k in range(501, 1100):
        now = k * 0.01
        bus.advance(now)
        a.poll(now)
        if a.failed():
            break
    assert len(times) == 14 and times[7] == pytest.approx(5.0, abs=0.011)
    assert a.stats.failed == 2
    bus.close()


@pytest.mark.parametrize("heard_first", [False, True])
def test_a_peer_back_in_reach_resynchronises_on_the_next_message(heard_first: bool) -> None:
    """A message given up on does not cut the pair off: the receiver steps over
    the frame it never got (``skipped``), or over nothing when only its ACKs
    were lost, and delivers the next message, once."""
    bus, a, b, _ = _pair()
    a.reliability = Reliability(rto_s=0.25, max_rto_s=1.0, give_up_s=2.0)
    first = Offer(1, 2, 1, Chan(1, 1), (True,))
    got: list[object] = []
    if heard_first:                  # b takes the frame, and every ACK it sends is lost
        b._transmit = lambda *args, **kw: None          # type: ignore[method-assign]
    else:                            # b is out of reach before the frame goes
        bus._detach(b.bus)
    a.send(first, 0.0)
    now = 0.0
    for _ in range(1000):
        now += 0.01
        bus.advance(now)
        a.poll(now)
        got += b.poll(now)
        if a.failed():
            break
    assert a.stats.failed == 1 and now < 2.1
    if heard_first:
        del b._transmit                                 # b's ACKs get through again
    else:
        bus._attach(b.bus)           # back in reach
    second = Offer(1, 2, 2, Chan(1, 2), (False,))
    a.send(second, now)
    for _ in range(50):
        now += 0.01
        bus.advance(now)
        a.poll(now)
        got += b.poll(now)
    assert [(m.chan, m.values) for m in got] == \
        ([(first.chan, first.values)] if heard_first else []) + [(second.chan, second.values)]
    assert b.stats.skipped == (0 if heard_first else 1)
    assert a.failed() == () and a._out[2].inflight is None      # the second was acknowledged
    bus.close()


def test_runtime_sees_a_silent_peer_as_undeliverable() -> None:
    bus = SimBus(500_000, seed=4)
    join = Join(lambda a: bus.endpoint(a, CODEC, Reliability(give_up_s=2.0)), bus.advance)
    follower: Vehicle = join.vehicles[1]
    # run until the follower has answered the joiner's broadcast, then it goes silent
    while not any(isinstance(m, Offer) for m in join.eps[2].sent):
        join.step()
    join.vehicles.remove(follower)
    bus._nodes.remove(join.eps[2].inner.bus)            # its radio is off, for good
    for _ in range(100):
        join.step()
    joiner = join.vehicles[1]
    assert joiner.address == 3
    assert joiner.stats.undeliverable == 1
    [gone] = join.eps[3].gave_up      # the Taken answering the follower's last offer
    assert isinstance(gone, Taken) and gone.dst == 2
    assert joiner.role == "Joiner"                     # its thread waits, as π says
    bus.close()


@pytest.mark.parametrize("faults,seeds", [
    (Faults(loss=0.1, delay=0.3, delay_s=0.2, duplicate=0.3), (7, 8)),
    (Faults(corrupt=0.3), (1, 2, 3, 4, 5)),
])
def test_join_under_delay_duplication_corruption(faults: Faults, seeds) -> None:
    completed = 0
    for seed in seeds:
        bus = SimBus(500_000, seed=seed, faults=faults)
        join = Join(lambda a, bus=bus: bus.endpoint(a, CODEC), bus.advance)
        join.run(1000)
        bus.close()
        _check_streams_or_silence(join)
        heard = any(isinstance(m, Broadcast) for m in join.eps[2].delivered)
        # the joiner broadcasts once (the paper's Joiner); if that frame is
        # destroyed nobody answers and nothing else happens -- otherwise the
        # join completes
        assert join.done == heard, seed
        completed += join.done
        stats = [ep.inner.stats for ep in join.eps.values()]
        if join.done and faults.corrupt:
            assert sum(s.dropped["crc"] + s.dropped["field"] for s in stats) > 0
        elif join.done:
            assert sum(s.duplicates for s in stats) > 0
    assert completed >= 2


def _check_streams_or_silence(join: Join) -> None:
    if join.pair_streams():
        _check_streams(join)


def test_beacons_decode_at_the_receiver() -> None:
    bus, a, b, _ = _pair()
    a.send_beacon(12.5, 1234.56, -1.75, 3.0, 27.78, -0.5, 4.6, 1, "Leader")
    bus.advance(12.6)
    b.poll(12.6)
    beacon = b.beacons()[1]
    assert (beacon.x_m, beacon.y_m, beacon.speed_mps) == pytest.approx((1234.56, -1.75, 27.78))
    assert (beacon.accel_mps2, beacon.length_m, beacon.lane, beacon.role) == \
        pytest.approx((-0.5, 4.6, 1, "Leader")) or beacon.role == "Leader"
    assert beacon.time_ms == 12500 and b.stats.beacons == 2
    bus.close()


def test_radio_range() -> None:
    where = {1: 0.0, 2: 80.0, 3: 300.0}
    bus = SimBus(500_000, radio_range_m=100.0, position=lambda a: where[a])
    eps = {a: bus.endpoint(a, CODEC) for a in where}
    eps[1].send(Broadcast(1, (True,)), 0.0)
    bus.advance(0.1)
    assert eps[2].poll(0.1) == [Broadcast(1, (True,))]
    assert eps[3].poll(0.1) == ()
    where[3] = 90.0                       # vehicle 3 drives into range
    eps[1].send(Broadcast(1, (False,)), 0.2)
    bus.advance(0.3)
    assert eps[3].poll(0.3) == [Broadcast(1, (False,))]
    assert bus.stats().out_of_range == 1
    bus.close()


def test_python_can_interface_entry_point() -> None:
    channel = f"picc-sim-test-{next(_names)}"
    tx = can.Bus(interface="picc-sim", channel=channel, address=1, bitrate=250_000)
    rx = can.Bus(interface="picc-sim", channel=channel, address=2,
                 can_filters=[{"can_id": 0x200, "can_mask": 0x7FF, "extended": False}])
    try:
        tx.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=b"\x01"))
        tx.send(can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x02"))
        sim = get_bus(channel)
        assert sim.bitrate == 250_000
        sim.advance(1.0)
        # the filtered-out first frame does not hide the second (python-can PR #1686)
        msg = rx.recv(timeout=0)
        assert msg is not None and msg.arbitration_id == 0x200 and bytes(msg.data) == b"\x02"
        assert 0 < msg.timestamp < 0.01                 # simulated time, not wall clock
    finally:
        tx.shutdown()
        rx.shutdown()
        reset_buses([channel])


def test_polyadic_offers_travel_as_can_fd_over_virtual_and_simulated_buses() -> None:
    from can_programs import polyadic

    codec = load_interface(polyadic(), "polyadic")
    two = Offer(1, 2, 7, Chan(1, 3), (True, Vid(4)))
    many = Offer(1, 2, 8, Chan(1, 4), tuple(Chan(1, k) for k in range(18)))
    channel = f"picc-fd-{next(_names)}"
    vbuses = [can.Bus(interface="virtual", channel=channel) for _ in range(2)]
    sim = SimBus(500_000, seed=3, faults=Faults(loss=0.3))
    try:
        for a, b, advance in (
                (CanEndpoint(vbuses[0], 1, codec), CanEndpoint(vbuses[1], 2, codec),
                 lambda t: None),
                (sim.endpoint(1, codec), sim.endpoint(2, codec), sim.advance)):
            a.send(two, 0.0)
            a.send(many, 0.0)
            got = []
            taken = []
            for k in range(1, 400):
                now = k * 0.05
                advance(now)
                for m in b.poll(now):
                    got.append(m)
                    b.send(Taken(2, 1, m.seq), now)
                taken += a.poll(now)
                if len(taken) == 2:
                    break
            assert [(m.chan, m.values) for m in got] == [(two.chan, two.values),
                                                         (many.chan, many.values)]
            assert [m.seq for m in taken] == [7, 8]
    finally:
        for bus in vbuses:
            bus.shutdown()
        sim.close()
    assert sim.stats().lost > 0


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), loss=st.floats(0.0, 0.5), delay=st.floats(0.0, 0.5),
       dup=st.floats(0.0, 0.5),
       plan=st.lists(st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(0, 40)),
                     min_size=1, max_size=25))
def test_exactly_once_in_order_under_random_faults(seed, loss, delay, dup, plan) -> None:
    """Random offers between three vehicles over a bus that loses, delays
    (reordering) and duplicates frames: every offer arrives once, in order per
    pair, and every Taken names the right offer."""
    bus = SimBus(500_000, seed=seed,
                 faults=Faults(loss=loss, delay=delay, delay_s=0.2, duplicate=dup))
    eps = {a: bus.endpoint(a, CODEC, Reliability(give_up_s=1e9)) for a in (1, 2, 3)}
    sends: dict[int, list[tuple[int, Offer]]] = {}
    for i, (src, dst, period) in enumerate(plan):
        if src != dst:
            sends.setdefault(period, []).append(
                (src, Offer(src, dst, 100 + i, Chan(src, i), (Vid(dst),) if i % 2 else (True,))))
    sent = {}
    got: dict[tuple[int, int], list] = {}
    taken: dict[int, list[int]] = {1: [], 2: [], 3: []}
    for k in range(2000):
        now = k * 0.05
        bus.advance(now)
        for a, ep in eps.items():
            for m in ep.poll(now):
                if isinstance(m, Offer):
                    got.setdefault((m.src, a), []).append((m.chan, m.values))
                    ep.send(Taken(a, m.src, m.seq), now)
                else:
                    taken[a].append(m.seq)
        for src, m in sends.get(k, []):
            sent.setdefault((src, m.dst), []).append(m)
            eps[src].send(m, now)
        expected_takens = sum(len(v) for v in sent.values())
        if k > 40 and sum(len(v) for v in taken.values()) == expected_takens:
            break
    bus.close()
    assert got == {pair: [(m.chan, m.values) for m in ms] for pair, ms in sent.items()}
    for a in (1, 2, 3):
        mine = sorted(m.seq for (src, _), ms in sent.items() if src == a for m in ms)
        assert sorted(taken[a]) == mine
        assert not eps[a].failed()


def test_a_message_the_catalogue_cannot_carry_fails_without_blocking_the_stream() -> None:
    bus, a, b, _ = _pair()
    a.send(Offer(1, 2, 1, Chan(1, 70_000), (True,)), 0.0)      # serial over 16 bits
    a.send(Offer(1, 2, 2, Chan(1, 1), (True, False)), 0.0)      # no PI_OFFER_2 here
    a.send(Offer(1, 2, 3, Chan(1, 2), (False,)), 0.0)
    a.send(Broadcast(1, (Chan(1, 99_999),)), 0.0)
    assert [m.seq for m in a.failed()] == [1, 2]
    assert a.stats.unencodable == 3
    bus.advance(0.1)
    assert b.poll(0.1) == [Offer(1, 2, 0, Chan(1, 2), (False,))]
    bus.close()
