"""Authenticated endpoints on the simulated bus: the bus's one check per frame
for all the receivers that share a codec and key (``SimNode.set_screen``)
gives each of them exactly what its own checks would, counted alike; and a
flood from one source that holds the key is held to its rate limit without
starving the others."""

from __future__ import annotations

import random

import can
import pytest
from can_harness import platoon
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can.codegen import load_interface
from picc.can.endpoint import CanEndpoint
from picc.can.secoc import TICKS_PER_S, Authenticator, RateLimit, Security
from picc.can.simbus import SimBus
from picc.runtime.transport import Broadcast
from picc.runtime.values import Vid

KEY = bytes(range(32))


@pytest.fixture(scope="module")
def codec():
    return load_interface(platoon(), "platoon")


# what an attacker (or a faulty node) puts on the bus: sealed frames, some
# replayed, some altered, some with a wrong key, garbage, odd kinds of frame,
# cut short or with the CAN FD padding set
kinds = st.sampled_from(["good", "replay", "flip", "other_key", "garbage", "remote",
                         "standard", "late", "short", "padding"])
scripts = st.lists(st.tuples(kinds, st.integers(0, 2**32)), min_size=1, max_size=40)


def messages(codec, script, sec: Security | None) -> list[tuple[int, can.Message]]:
    """The frames of ``script``, each with its ``r`` (``timestamp``: when sent)."""
    seal = Authenticator(sec) if sec else None
    stranger = Authenticator(Security(bytes(32))) if sec else None
    sent: list[tuple[int, bytes]] = []
    out = []
    t = 0.0
    for kind, r in script:
        t += 0.001 + (r % 50) / 1000
        rng = random.Random(r)
        fid, pdu = codec.encode_bcast(3 + r % 5, r % 16, (Vid(r % 200),))
        data = seal.seal(fid, pdu, t) if seal else pdu
        if kind == "replay" and sent:
            fid, data = rng.choice(sent)
        elif kind == "flip":
            bit = rng.randrange(8 * len(data))
            data = bytes(b ^ (1 << bit % 8 if i == bit // 8 else 0) for i, b in enumerate(data))
        elif kind == "other_key" and stranger:
            data = stranger.seal(fid, pdu, t)
        elif kind == "garbage":
            data = rng.randbytes(len(data))
        elif kind == "late":
            data = seal.seal(fid, pdu, max(0.0, t - 3.0)) if seal else data
        elif kind == "short":                       # the trailer cut (CAN FD: to 8 bytes)
            data = data[:8] if len(data) > 8 else data[:-1]
        elif kind == "padding" and len(data) > 8:   # a CAN FD pad byte set
            data = data[:-1] + bytes([1 + r % 255])
        sent.append((fid, data))
        out.append((r, can.Message(
            timestamp=t, arbitration_id=fid if kind != "standard" else 0x123,
            is_extended_id=kind != "standard", data=data if kind != "remote" else b"",
            is_remote_frame=kind == "remote", is_fd=len(data) > 8 and kind != "remote",
            bitrate_switch=len(data) > 8)))
    return out


def counts(endpoint: CanEndpoint) -> dict:
    """What ``endpoint`` counted of what it received."""
    s = endpoint.stats.as_dict()
    s.pop("frames_sent"), s.pop("acks_sent")
    return s


@settings(max_examples=60, deadline=None)
@given(scripts, st.booleans())
def test_the_shared_check_gives_each_receiver_what_its_own_would(codec, script, secured) -> None:
    sec = Security(KEY) if secured else None
    bus = SimBus(500_000)
    # the same codec and key: the first two share the bus's check; the third
    # logs what it receives, so it checks every frame itself
    screened = [bus.endpoint(a, codec, security=sec) for a in (1, 2)]
    logged: list[can.Message] = []
    own = bus.endpoint(9, codec, security=sec, log=logged.append)
    assert own._fold is None and all(e._fold is not None for e in screened)
    sender = bus.channel(None)
    t = 0.0
    for r, msg in messages(codec, script, sec):
        t = msg.timestamp
        sender.send(msg)
        if r % 3 == 0:                                   # poll now and then, as a loop does
            bus.advance(t)
            got = [e.poll(t) for e in (*screened, own)]
            assert got[0] == got[1] == got[2]
    bus.advance(t + 1.0)
    got = [e.poll(t + 1.0) for e in (*screened, own)]
    assert got[0] == got[1] == got[2]
    stats = [counts(e) for e in (*screened, own)]
    assert stats[0] == stats[1] == stats[2]
    assert stats[2]["frames_received"] == len(script) == len(logged)


@settings(max_examples=40, deadline=None)
@given(scripts, st.booleans())
def test_python_can_messages_are_checked_as_the_shared_frames_are(codec, script, secured) -> None:
    # an endpoint on a node with python-can filters (passing everything) reads
    # python-can messages and checks them itself; polled as each frame arrives
    # (it judges freshness at the poll, the shared check at the arrival)
    sec = Security(KEY) if secured else None
    bus = SimBus(500_000)
    screened = bus.endpoint(1, codec, security=sec)
    node = bus.channel(2, can_filters=[{"can_id": 0, "can_mask": 0}])
    viacan = CanEndpoint(node, 2, codec, security=sec)
    assert viacan._fold is None and screened._fold is not None
    sender = bus.channel(None)
    for _, msg in messages(codec, script, sec):
        sender.send(msg)
        t = msg.timestamp + 0.0005                      # every frame here ends within 0.5 ms
        bus.advance(t)
        assert screened.poll(t) == viacan.poll(t)
    assert counts(screened) == counts(viacan)
    assert counts(viacan)["frames_received"] == len(script)
    if secured:
        kinds_sent = {k for k, _ in script}
        dropped = counts(viacan)["dropped"]
        for kind, why in (("short", "auth_short"), ("padding", "auth_padding")):
            assert (kind in kinds_sent) <= (dropped.get(why, 0) > 0)


def test_an_insider_flood_is_held_to_its_rate_and_starves_no_one(codec) -> None:
    sec = Security(KEY)
    bus = SimBus(500_000)
    rx = bus.endpoint(1, codec, security=sec, rate_limit=RateLimit(rate_hz=50.0, burst=20.0))
    insider = bus.endpoint(2, codec, security=sec)          # holds the key, floods
    honest = bus.endpoint(3, codec, security=sec)
    heard: list[Broadcast] = []
    t = 0.0
    for step in range(20):                                  # 2 s
        for i in range(100):                                # 1000 frames/s from one source
            insider.send(Broadcast(2, (Vid(i % 200),)), t + i / 1000)
        honest.send(Broadcast(3, (Vid(step),)), t)          # 10 a second
        t += 0.1
        bus.advance(t)
        heard += [m for m in rx.poll(t) if isinstance(m, Broadcast)]
    limited = rx.stats.dropped["rate_limited"]
    from_insider = sum(1 for m in heard if m.src == 2) + rx.stats.bcast_duplicates
    # the bucket: a burst of 20 and 50 a second for the 2 s, give or take a poll
    assert 2000 - 20 - 50 * 2 - 10 <= limited <= 2000 - 20 - 50 * 2 + 10
    assert from_insider + limited == 2000
    assert [m.values[0].addr for m in heard if m.src == 3] == list(range(20))


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["good", "forged", "padding", "garbage"]), st.booleans(),
       st.lists(st.floats(0.0, 20.0), min_size=1, max_size=30))
def test_a_frame_checked_again_later_is_judged_as_a_new_one(codec, kind, secured, times) -> None:
    # one record queued again and again (a flood's repeat, a delayed copy): the
    # check kept on it for earlier arrivals gives what a first check would
    from picc.can.simbus import _Frame
    sec = Security(KEY) if secured else None
    bus = SimBus(500_000)
    ep = bus.endpoint(1, codec, security=sec)
    node = bus.channel(None)
    fid, pdu = codec.encode_bcast(3, 5, (Vid(7),))
    data = Authenticator(sec).seal(fid, pdu, 4.0) if sec else pdu
    if kind == "forged":
        data = data[:len(pdu) + 2] + bytes(4) + data[len(pdu) + 6:]
    elif kind == "padding" and len(data) > 8:
        data = data[:-1] + b"\x01"
    elif kind == "garbage":
        data = bytes(len(data))
    record = node.frame(fid, data, len(data) > 8, len(data) > 8)
    reasons = set()
    for t in sorted(times):
        got = ep._check_shared(record, t)
        record.decoded = got
        fresh = ep._check_shared(_Frame(node, fid, record.data, True, record.fd, record.brs), t)
        assert got[:6] == fresh[:6]
        reasons.add(got[2])
    if secured and kind == "good":             # sealed at 4 s: fresh within 1 s of it
        assert (None in reasons) == any(3.0 <= t <= 5.0 for t in times)


def test_a_freshness_before_the_clocks_started_is_stale_not_a_crash(codec) -> None:
    # at 0.5 s the low bits 0xFFFF rebuild to -1, within the window: no sender
    # ever had it (it would be a time before 0), and no MAC can be made of it
    auth = Authenticator(Security(KEY))
    assert auth.freshness(0xFFFF, 0.5) is None
    fid, pdu = codec.encode_bcast(7, 0, (Vid(1),))
    data = pdu + (0xFFFF).to_bytes(2, "little") + bytes(4)
    bus = SimBus(500_000)
    ep = bus.endpoint(1, codec, security=Security(KEY))
    bus.channel(2).send_frame(fid, data, 0.5 - 1 / TICKS_PER_S, True, True)   # padded to 12
    bus.advance(1.0)
    ep.poll(1.0)
    assert ep.stats.dropped == {"auth_stale": 1}
