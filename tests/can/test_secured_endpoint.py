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
from picc.can.secoc import Authenticator, RateLimit, Security
from picc.can.simbus import SimBus
from picc.runtime.transport import Broadcast
from picc.runtime.values import Vid

KEY = bytes(range(32))


@pytest.fixture(scope="module")
def codec():
    return load_interface(platoon(), "platoon")


# what an attacker (or a faulty node) puts on the bus: sealed frames, some
# replayed, some altered, some with a wrong key, garbage, odd kinds of frame
kinds = st.sampled_from(["good", "replay", "flip", "other_key", "garbage", "remote",
                         "standard", "late"])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(kinds, st.integers(0, 2**32)), min_size=1, max_size=40),
       st.booleans())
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
    seal = Authenticator(sec) if sec else None
    stranger = Authenticator(Security(bytes(32))) if sec else None
    sent: list[tuple[int, bytes]] = []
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
        sent.append((fid, data))
        msg = can.Message(timestamp=t, arbitration_id=fid if kind != "standard" else 0x123,
                          is_extended_id=kind != "standard", data=data if kind != "remote"
                          else b"", is_remote_frame=kind == "remote", is_fd=len(data) > 8
                          and kind != "remote", bitrate_switch=len(data) > 8)
        sender.send(msg)
        if r % 3 == 0:                                   # poll now and then, as a loop does
            bus.advance(t)
            got = [e.poll(t) for e in (*screened, own)]
            assert got[0] == got[1] == got[2]
    bus.advance(t + 1.0)
    got = [e.poll(t + 1.0) for e in (*screened, own)]
    assert got[0] == got[1] == got[2]
    stats = [e.stats.as_dict() for e in (*screened, own)]
    for s in stats:
        s.pop("frames_sent"), s.pop("acks_sent")
    assert stats[0] == stats[1] == stats[2]
    assert stats[2]["frames_received"] == len(script) == len(logged)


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
