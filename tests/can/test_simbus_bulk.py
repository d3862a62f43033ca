"""Frames of a set queued in bulk (``SimNode.frame_set``, ``send_set``: the
flood's path) are the frames ``send_record`` would queue one by one: the same
arbitration against the other frames, the same arrival times, latencies,
counts and load, the same deliveries to every receiver, and each refused or
passed by a secured receiver exactly as when it comes alone (issue 16: the
flood is made cheaper, not lighter)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from can_harness import platoon
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can.codegen import load_interface
from picc.can.secoc import Authenticator, Security
from picc.can.simbus import Faults, SimBus
from picc.runtime.transport import Broadcast
from picc.runtime.values import Vid

KEY = bytes(range(32))
CODEC = load_interface(platoon(), "platoon")
SEC = Security(KEY)


def pool(seed: int, n: int) -> list[tuple[int, bytes]]:
    """Secured-looking broadcasts from made-up sources: mostly forged (a
    random MAC, a truncated freshness from a few values), some sealed with the
    key (they pass where fresh), some cut short or with the padding set."""
    rng = random.Random(seed)
    seal = Authenticator(SEC)
    out = []
    for i in range(n):
        fid, pdu = CODEC.encode_bcast(100 + rng.randrange(50), rng.randrange(16),
                                      (Vid(rng.randrange(200)),))
        kind = rng.random()
        if kind < 0.15:
            data = seal.seal(fid, pdu, rng.uniform(0.0, 3.0))
        else:
            tfv = rng.choice([1, 1, 1, 40_000, rng.randrange(1 << 16)])
            data = pdu + tfv.to_bytes(2, "little") + rng.randbytes(4)
            data += bytes(16 - len(data)) if len(data) > 8 else b""
            if kind > 0.95:
                data = data[:-1] + b"\x01"            # padding set
            elif kind > 0.9:
                data = data[:6]                        # too short to be secured
        out.append((fid, data))
    return out


def run(bulk: bool, script: list, frames: list[tuple[int, bytes]], *, faults: Faults | None,
        ranged: bool, listen: bool, addressed: bool, switch: bool = False) -> tuple:
    bus = SimBus(500_000, seed=7, faults=faults, radio_range_m=100.0 if ranged else None,
                 position=(lambda a: {1: 0.0, 2: 150.0, 3: 50.0, 4: 90.0, 5: 20.0, 6: 75.0}[a])
                 if ranged else None)
    logged: list[tuple] = []
    if listen:
        bus.add_listener(lambda m: logged.append((m.timestamp, m.arbitration_id,
                                                  bytes(m.data))))
    a, b = bus.channel(1), bus.channel(2)
    plain = bus.channel(3)                              # python-can style: every frame
    eps = [bus.endpoint(4, CODEC, security=SEC), bus.endpoint(5, CODEC, security=SEC)]
    x = bus.channel(6 if addressed else None, receive=False)   # the flood's node
    records = [x.frame(fid, data, len(data) > 8, len(data) > 8) for fid, data in frames]
    fset = x.frame_set(records) if bulk else None
    got: list = []
    for k, (until, real, idx, times) in enumerate(script):
        if k == 1 and switch:                          # faults from the second step on
            bus.faults = Faults(delay=0.3, delay_s=0.003, duplicate=0.2)
        for who, can_id, data, t in real:
            (a if who else b).send_frame(can_id, data, t, len(data) > 8, len(data) > 8)
        if bulk:
            x.send_set(fset, idx, times)
        else:
            for i, t in zip(idx, times):
                x.send_record(records[i], t)
        bus.advance(until)
        got.append([(t, f.can_id, f.data) for t, f in plain.take_frames()])
        got.append([sorted(vars(m).items()) if hasattr(m, "__dict__") else m
                    for e in eps for m in e.poll(until)])
    s = bus.stats()
    exact = (s.frames, s.bits, s.stuff_bits, s.deliveries, s.lost, s.out_of_range, s.delayed,
             s.duplicated, s.corrupted, s.foreign_source, s.frames_by_id, s.latency_median_s,
             s.latency_max_s, s.duration_s, s.max_window_load, bus.window_loads())
    close = s.busy_s
    return got, logged, exact, close, [e.stats.as_dict() for e in eps]


ID_LO, ID_HI = 0x0C00_0001, 0x1CFF_FF02      # above and below the broadcasts' priority


@st.composite
def scripts(draw: st.DrawFn) -> tuple[list, int]:
    steps = draw(st.integers(1, 6))
    period = draw(st.sampled_from([0.01, 0.1, 0.5]))
    n_pool = draw(st.integers(1, 40))
    t = draw(st.floats(0.0, 3.0))                      # near the freshness cycle's wrap, too
    out = []
    for k in range(steps):
        until = round(t + period, 6)
        idx, times = [], []
        at = t
        for _ in range(draw(st.integers(0, 30))):
            at += draw(st.sampled_from([0.0, 1e-5, 2e-4, 0.002, 0.004]))  # together, waiting, apart
            if at >= until + 0.01:
                break
            idx.append(draw(st.integers(0, n_pool - 1)))
            times.append(at)
        real = [(draw(st.booleans()), draw(st.sampled_from([ID_LO, ID_HI])),
                 bytes(draw(st.sampled_from([0, 3, 8, 16, 64]))),
                 draw(st.floats(t - 0.001, until + 0.002)))
                for _ in range(draw(st.integers(0, 4)))]
        out.append((until, real, idx, times))
        t = max([until] + times)
    return out, n_pool


@settings(max_examples=150, deadline=None)
@given(scripts(), st.integers(0, 2**16), st.booleans(), st.booleans(), st.booleans(),
       st.booleans(), st.booleans())
def test_a_set_queued_in_bulk_is_what_its_records_queued_one_by_one_make(
        script: tuple[list, int], seed: int, faulty: bool, ranged: bool, listen: bool,
        addressed: bool, switch: bool) -> None:
    steps, n_pool = script
    frames = pool(seed, n_pool)
    faults = Faults(loss=0.1, delay=0.1, delay_s=0.003, duplicate=0.1) if faulty else None
    one, many = (run(bulk, steps, frames, faults=faults, ranged=ranged, listen=listen,
                     addressed=addressed, switch=switch) for bulk in (False, True))
    assert many[0] == one[0]                           # deliveries, in order, at the same times
    assert many[1] == one[1]                           # what the bus's listeners see
    assert many[2] == one[2]                           # counts, latencies, load per window
    assert many[3] == pytest.approx(one[3], rel=1e-12)  # busy time: a record's added up at the end
    assert many[4] == one[4]                           # each endpoint's counts, by reason


def test_an_authentic_frame_among_forgeries_of_one_freshness_passes_as_it_would_alone() -> None:
    # every record carries the same truncated freshness (the flood's own
    # case, judged once per run of frames), one of them sealed with the key:
    # where fresh it passes, once (then its repeats are replays), as one by one
    seal = Authenticator(SEC)
    rng = random.Random(9)
    fid, pdu = CODEC.encode_bcast(120, 3, (Vid(7),))
    good = seal.seal(fid, pdu, 2.0)
    tfv = int.from_bytes(good[len(pdu):len(pdu) + 2], "little")
    frames = [(fid, good)]
    for _ in range(30):
        f, p = CODEC.encode_bcast(100 + rng.randrange(50), rng.randrange(16), (Vid(9),))
        frames.append((f, p + tfv.to_bytes(2, "little") + rng.randbytes(4)))
    script = []
    for k in range(40):                                # 1 s to 5 s, the sealed one now and then
        t0 = 1.0 + 0.1 * k
        times = [t0 + 0.002 * i for i in range(40)]
        script.append((round(t0 + 0.1, 6), [], [rng.randrange(len(frames)) if i % 13 else 0
                                                  for i in range(40)], times))
    one, many = (run(bulk, script, frames, faults=None, ranged=False, listen=False,
                     addressed=False) for bulk in (False, True))
    assert many[:3] == one[:3] and many[4] == one[4]
    assert many[3] == pytest.approx(one[3], rel=1e-12)
    stats = many[4][0]
    assert stats["delivered"] == 1 and stats["dropped"]["auth_replay"] > 0
    assert stats["dropped"]["auth_mac"] > 0 and stats["dropped"]["auth_stale"] > 0


def test_a_flood_set_is_refused_and_counted_by_every_receiver_and_takes_the_bus() -> None:
    bus = SimBus(500_000)
    eps = [bus.endpoint(a, CODEC, security=SEC) for a in range(1, 6)]
    talker = bus.endpoint(6, CODEC, security=SEC)
    x = bus.channel(None, receive=False)
    rng = random.Random(3)
    frames = []                                        # forgeries as the flood makes them
    for _ in range(64):
        fid, pdu = CODEC.encode_bcast(100 + rng.randrange(50), rng.randrange(16),
                                      (Vid(rng.randrange(200)),))
        frames.append((fid, pdu + (1).to_bytes(2, "little") + rng.randbytes(4)))
    fset = x.frame_set([x.frame(fid, data, True, True) for fid, data in frames])
    sent = 0
    for k in range(100):                               # 5 s at 500 frames/s, 50 per 0.1 s
        times = k * 0.1 + 0.002 * np.arange(50)
        x.send_set(fset, np.arange(50) % len(frames), times)
        sent += 50
        talker.send(Broadcast("go", (Vid(6),)), k * 0.1 + 0.001)
        bus.advance((k + 1) * 0.1)
        for e in eps:
            e.poll((k + 1) * 0.1)
    s = bus.stats()
    assert s.frames == sent + 100 and s.foreign_source == sent
    assert sum(n for i, n in s.frames_by_id.items() if i & 0xFF >= 100) == sent
    one = x.simbus._wire(fset.frames[0])[2]
    assert s.busy_s > sent * one * 0.99 and 0.0 < s.latency_median_s < 0.001
    for e in eps:
        st_ = e.stats
        refused = st_.dropped["auth_mac"] + st_.dropped["auth_stale"]
        assert refused == sent and st_.frames_received == sent + 100
        assert st_.delivered == 100                    # the talker's broadcasts all got through


@settings(max_examples=300, deadline=None)
@given(st.integers(0, (1 << 16) - 1), st.floats(0.0, 1e4), st.floats(0.0, 2.0))
def test_a_freshness_the_same_at_both_ends_of_a_span_is_the_same_throughout(
        tfv: int, t0: float, span: float) -> None:
    auth = Authenticator(SEC)
    same, f = auth.freshness_over(tfv, t0, t0 + span)
    inside = [auth.freshness(tfv, t) for t in np.linspace(t0, t0 + span, 400).tolist()]
    if same:
        assert set(inside) == {f}
    else:
        assert len(set(inside)) > 1 or inside[0] is None    # it changes, or may: stale at both ends


def test_a_set_is_queued_by_its_node_with_indices_in_range() -> None:
    bus = SimBus(500_000)
    a, b = bus.channel(1), bus.channel(2)
    fset = a.frame_set([a.frame(0x18FF0001, b"\x01")])
    with pytest.raises(ValueError, match="node that made it"):
        b.send_set(fset, [0], [0.0])
    with pytest.raises(ValueError, match="node that made it"):
        b.frame_set([a.frame(0x18FF0001, b"\x01")])
    with pytest.raises(IndexError):
        a.send_set(fset, [1], [0.0])
    with pytest.raises(IndexError):
        a.send_set(fset, [-1], [0.0])
    with pytest.raises(ValueError, match="length"):
        a.send_set(fset, [0, 0], [0.0])
    a.send_set(fset, np.zeros(2, dtype=np.int32), np.array([0, 1]))   # any ints, any numbers
    a.send_set(fset, (0, 0), (2, 2.5))
    bus.advance(3.0)
    assert bus.stats().frames == 4
