"""Authenticated frames, rate limits and attacks on the bus (issue 16).

With ``[can] security`` on, spoofed offers, replayed broadcasts and forged
frames at every step of a join in the homogeneous experiment leave 4/4 joins
completed and no collision, and a 500 frames/s broadcast flood from made-up
addresses leaves every join completed (its cost in time is measured by
``bench/bench_security.py``, not here); with security off, the same attacks
are seen in the counters the summary reports."""

from __future__ import annotations

import hmac
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can.secoc import TICKS_PER_S, Authenticator, Buckets, RateLimit, Security, key_for_group
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import run
from picc.sim.prepare import prepare

HOMOGENEOUS = Path("examples/platoon/homogeneous.toml")
KEY = bytes(range(32))


# ------------------------------------------------------------ the scheme

def test_a_sealed_frame_opens_once() -> None:
    tx, rx = Authenticator(Security(KEY)), Authenticator(Security(KEY))
    pdu = b"\x01\x02\x03\x04\x05"
    data = tx.seal(0x0C41FF03, pdu, 10.0)
    assert len(data) == 12 and data[:5] == pdu                      # 5 + 2 + 4 -> FD 12
    assert rx.open(0x0C41FF03, data, 5, 3, 10.05) == (pdu, "")
    assert rx.open(0x0C41FF03, data, 5, 3, 10.06) == (None, "auth_replay")


@pytest.mark.parametrize("now, why", [(20.0, "auth_stale"), (8.5, "auth_stale")])
def test_an_old_or_early_frame_is_stale(now: float, why: str) -> None:
    tx, rx = Authenticator(Security(KEY)), Authenticator(Security(KEY))
    data = tx.seal(0x0C41FF03, b"\x01\x02\x03\x04\x05", 10.0)
    assert rx.open(0x0C41FF03, data, 5, 3, now) == (None, why)


def test_freshness_survives_its_wrap_and_a_long_silence() -> None:
    tx, rx = Authenticator(Security(KEY)), Authenticator(Security(KEY))
    cycle = (1 << 16) / TICKS_PER_S
    for t in (0.5, 0.5 + cycle, 0.5 + 7.5 * cycle, 1000.0):      # the low bits repeat
        data = tx.seal(0x08210102, bytes(8), t)
        assert rx.open(0x08210102, data, 8, 2, t + 0.2)[1] == ""


def test_another_key_or_another_id_fails() -> None:
    tx = Authenticator(Security(KEY))
    data = tx.seal(0x0C41FF03, b"\x01\x02\x03\x04\x05", 1.0)
    other = Authenticator(Security(key_for_group(KEY, 1)))
    assert other.open(0x0C41FF03, data, 5, 3, 1.0) == (None, "auth_mac")
    rx = Authenticator(Security(KEY))
    assert rx.open(0x0C41FF04, data, 5, 4, 1.0) == (None, "auth_mac")   # moved to another SA


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=1, max_size=16), st.data())
def test_any_change_to_a_secured_frame_is_refused(pdu: bytes, data: st.DataObject) -> None:
    tx, rx = Authenticator(Security(KEY)), Authenticator(Security(KEY))
    frame = bytearray(tx.seal(0x08210102, pdu, 5.0))
    bit = data.draw(st.integers(0, 8 * len(frame) - 1))
    frame[bit // 8] ^= 1 << (bit % 8)
    got, why = rx.open(0x08210102, bytes(frame), len(pdu), 2, 5.0)
    assert got is None and why in ("auth_mac", "auth_stale", "auth_padding")


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=16, max_size=100), st.integers(0, 0x1FFFFFFF),
       st.binary(max_size=46), st.floats(0.0, 1e6), st.integers(3, 16))
def test_the_mac_is_truncated_hmac_sha256_over_id_pdu_and_freshness(
        key: bytes, can_id: int, pdu: bytes, now: float, mac_bytes: int) -> None:
    # the documented formula, with the standard library's HMAC (keys longer
    # than SHA-256's block hashed first, as RFC 2104 says)
    tx = Authenticator(Security(key, mac_bytes=mac_bytes))
    data = tx.seal(can_id, pdu, now)
    fresh = max(1, int(now * TICKS_PER_S))          # strictly above the initial 0
    mac = hmac.digest(key, can_id.to_bytes(4, "big") + pdu + fresh.to_bytes(8, "big"),
                      "sha256")[:mac_bytes]
    assert data[len(pdu) + 2:len(pdu) + 2 + mac_bytes] == mac
    rx = Authenticator(Security(key, mac_bytes=mac_bytes))
    assert rx.verify(can_id, data, len(pdu), now + 0.01) == (fresh, "")


def test_keys_are_per_platoon_and_checked() -> None:
    assert key_for_group(KEY, 0) != key_for_group(KEY, 1)
    with pytest.raises(ValueError):
        Security(b"short")
    with pytest.raises(ValueError):
        Security(KEY, window_s=3.0)       # half the 4 s freshness cycle at most


def test_a_bucket_per_source() -> None:
    b = Buckets(RateLimit(rate_hz=10.0, burst=5.0))
    assert [b.take(7, 0.0) for _ in range(6)] == [True] * 5 + [False]
    assert b.take(8, 0.0)                                   # another source: its own bucket
    assert b.take(7, 0.1) and not b.take(7, 0.1)            # 10/s refills one in 0.1 s


# ------------------------------------------------------------ the experiment

def _scenario(tmp_path: Path, can: str, duration: float = 60.0) -> Path:
    text = HOMOGENEOUS.read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"')
    text = text.replace("duration_s = 60.0", f"duration_s = {duration}")
    path = tmp_path / "attack.toml"
    path.write_text(text + "\n[can]\n" + can, encoding="utf-8")
    return path


def _summary(tmp_path: Path, can: str) -> dict:
    diags = Diagnostics()
    got = prepare(str(_scenario(tmp_path, can)), diags, SourceMap())
    assert got is not None, [d.message for d in diags]
    sc, ctl = got
    return report.summary(run(sc, ctl))


ATTACKS = {
    "spoof_offer": '[[can.attacks]]\nkind = "spoof_offer"\n',
    "replay": '[[can.attacks]]\nkind = "replay"\ndelay_s = 10.0\n',
    "forge": '[[can.attacks]]\nkind = "forge"\n',
    "all": '[[can.attacks]]\nkind = "spoof_offer"\n[[can.attacks]]\nkind = "replay"\n'
           '[[can.attacks]]\nkind = "forge"\n',
}


@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_with_authentication_every_join_completes_under_attack(attack: str, tmp_path: Path) -> None:
    s = _summary(tmp_path, 'security = "hmac-sha256"\n' + ATTACKS[attack])
    sec = s["security"]
    assert s["joins"]["completed"] == 4 and s["collisions"] == 0
    assert sec["authenticated"] and sum(sec["attack_frames"].values()) > 0
    # every attack frame reached 8 receivers (the vehicles but none it spoofs)
    # and each was refused: no forged MAC passed, no replay was fresh
    assert sum(sec["rejected"].values()) >= 8 * sum(sec["attack_frames"].values())
    assert set(sec["rejected"]) <= {"auth_mac", "auth_stale", "auth_replay"}
    if attack == "replay":
        assert sec["rejected"].get("auth_stale", 0) > 0


def test_with_authentication_a_flood_from_made_up_addresses_starves_nothing(tmp_path: Path) -> None:
    s = _summary(tmp_path, 'security = "hmac-sha256"\n[[can.attacks]]\nkind = "flood"\n'
                 'rate_hz = 500.0\n')
    sec = s["security"]
    assert s["joins"]["completed"] == 4 and s["collisions"] == 0
    assert 29_000 <= sec["attack_frames"]["flood"] <= 30_100          # 500/s for 60 s
    assert sec["foreign_source_frames"] == sec["attack_frames"]["flood"]
    # every flood frame refused by each of the nine vehicles, and counted
    assert sum(sec["rejected"].values()) == 9 * sec["attack_frames"]["flood"]
    assert set(sec["rejected"]) <= {"auth_mac", "auth_stale"}


def _run(tmp_path: Path, can: str, duration: float = 60.0) -> Any:
    got = prepare(str(_scenario(tmp_path, can, duration)), Diagnostics(), SourceMap())
    assert got is not None
    return run(*got)


UNTIMED = ("loop_s", "loop_cpu_s", "setup_s", "wall_time_s", "real_time_factor")


def test_a_flood_takes_the_bus_and_each_vehicle_refuses_and_counts_every_frame(
        tmp_path: Path) -> None:
    from picc.can.simbus import SimBus

    quiet = _run(tmp_path, 'security = "hmac-sha256"\n')
    flooded = _run(tmp_path, 'security = "hmac-sha256"\n[[can.attacks]]\nkind = "flood"\n'
                   'rate_hz = 500.0\n')
    n = flooded.attacks_injected["flood"]
    s, q = report.summary(flooded), report.summary(quiet)
    assert s["joins"]["completed"] == 4 and s["collisions"] == 0
    # each of the nine vehicles got every flood frame besides what it got
    # without the flood, refused each (forged MAC, or a freshness out of its
    # window) and counted it; none reached a controller
    for got, alone in zip(flooded.endpoint_stats, quiet.endpoint_stats, strict=True):
        assert got["frames_received"] == alone["frames_received"] + n
        assert got["dropped"]["auth_mac"] + got["dropped"]["auth_stale"] == n
        assert got["delivered"] == alone["delivered"]
    # on the bus: every flood frame counted, its time on the wire in the load
    assert s["can"]["frames"] == q["can"]["frames"] + n
    one = SimBus(500_000)._wire(SimBus(500_000).channel(None).frame(
        0x0C41FF80, bytes(12), True, True))[2]           # a flood frame: 12 bytes, CAN FD
    extra = (s["can"]["mean_bus_load"] - q["can"]["mean_bus_load"]) * 60.0
    assert extra == pytest.approx(n * one, rel=0.05)
    assert s["can"]["max_bus_load"] > q["can"]["max_bus_load"] + 0.05


def test_a_flood_queued_in_bulk_runs_as_its_frames_queued_one_by_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from picc.can.simbus import SimNode

    can = 'security = "hmac-sha256"\n[[can.attacks]]\nkind = "flood"\nrate_hz = 500.0\n'
    bulk = _run(tmp_path, can, 20.0)

    def one_by_one(self: SimNode, fset: object, idx: object, times: object) -> None:
        for i, t in zip(list(idx), list(times)):           # type: ignore[call-overload]
            self.send_record(fset.frames[int(i)], float(t))  # type: ignore[attr-defined]
    monkeypatch.setattr(SimNode, "send_set", one_by_one)
    single = _run(tmp_path, can, 20.0)

    def untimed(r: object) -> dict:
        out = {k: v for k, v in report.summary(r).items() if k not in UNTIMED}
        out["can"] = {k: v for k, v in out["can"].items() if "load" not in k}
        return out
    assert untimed(bulk) == untimed(single)            # the trace's hash among them
    assert report.trace_hash(bulk) == report.trace_hash(single)
    assert bulk.endpoint_stats == single.endpoint_stats
    for a, b in zip(bulk.bus_stats, single.bus_stats, strict=True):
        assert (a.frames, a.bits, a.deliveries, a.frames_by_id, a.latency_median_s) == \
            (b.frames, b.bits, b.deliveries, b.frames_by_id, b.latency_median_s)
        assert a.busy_s == pytest.approx(b.busy_s, rel=1e-12)   # added up in bulk


@pytest.mark.parametrize("can", ['security = "hmac-sha256"\n', ""])
def test_a_flooded_run_is_repeatable(tmp_path: Path, can: str) -> None:
    path = _scenario(tmp_path, can + '[[can.attacks]]\nkind = "flood"\nrate_hz = 500.0\n', 3.0)
    got = prepare(str(path), Diagnostics(), SourceMap())
    assert got is not None
    first, again = (run(*got) for _ in range(2))
    timing = ("loop_s", "loop_cpu_s", "setup_s", "wall_time_s", "real_time_factor")

    def untimed(r: object) -> dict:
        return {k: v for k, v in report.summary(r).items() if k not in timing}
    assert untimed(first) == untimed(again)
    assert first.endpoint_stats == again.endpoint_stats
    assert first.attacks_injected == again.attacks_injected


def test_without_authentication_a_flood_is_seen_by_the_medium_and_reported(
        tmp_path: Path) -> None:
    # 4 s: each fake broadcast reaches the controllers (a thread per follower)
    diags = Diagnostics()
    got = prepare(str(_scenario(tmp_path, '[[can.attacks]]\nkind = "flood"\nrate_hz = 500.0\n',
                                4.0)), diags, SourceMap())
    assert got is not None, [d.message for d in diags]
    s = report.summary(run(*got))
    sec = s["security"]
    assert not sec["authenticated"] and sum(sec["rejected"].values()) == 0
    assert 1_990 <= sec["attack_frames"]["flood"] <= 2_060   # 500/s for 4 s (and its last period)
    assert sec["foreign_source_frames"] == sec["attack_frames"]["flood"]
    assert f"{sec['foreign_source_frames']} frames with a foreign source address" \
        in report.text(s)


def test_without_authentication_spoofed_offers_break_the_joins_and_show(tmp_path: Path) -> None:
    s = _summary(tmp_path, ATTACKS["spoof_offer"])
    sec = s["security"]
    assert not sec["authenticated"]
    assert s["joins"]["completed"] < 4                      # the attack bites
    # the medium saw frames whose source address is not their sender's
    assert sec["foreign_source_frames"] == sec["attack_frames"]["spoof_offer"] > 0
    assert "security: off" in report.text(s)


def test_without_authentication_replays_are_counted(tmp_path: Path) -> None:
    s = _summary(tmp_path, ATTACKS["replay"])
    sec = s["security"]
    assert sec["attack_frames"]["replay"] == 4              # the four joiners' broadcasts
    assert sec["repeated_broadcasts"] >= 4 * 4              # heard again by the others


def test_without_authentication_forgeries_conflict_with_the_real_frames(tmp_path: Path) -> None:
    s = _summary(tmp_path, ATTACKS["forge"])
    sec = s["security"]
    assert sec["foreign_source_frames"] == sec["attack_frames"]["forge"] > 0
    assert sec["conflicting_frames"] > 0 or s["joins"]["completed"] < 4


def test_security_costs_bus_load_and_latency_that_the_summary_reports(tmp_path: Path) -> None:
    plain = _summary(tmp_path, "")
    secured = _summary(tmp_path, 'security = "hmac-sha256"\n')
    assert secured["joins"]["completed"] == plain["joins"]["completed"] == 4
    assert secured["can"]["frames"] == plain["can"]["frames"]
    assert secured["can"]["max_bus_load"] > plain["can"]["max_bus_load"]
    assert secured["can"]["latency_median_s"] >= plain["can"]["latency_median_s"]


@pytest.mark.parametrize("values, can, fits", [
    (12, "mac_bytes = 16\nfreshness_bytes = 4\n", False),   # 48 + 20 bytes
    (12, "mac_bytes = 12\nfreshness_bytes = 4\n", True),    # 48 + 16: 64
    (16, "", False),                                        # 64 bytes: no room at all
])
def test_a_spec_whose_frames_leave_no_room_for_the_trailer_is_refused(
        tmp_path: Path, values: int, can: str, fits: bool) -> None:
    spec = tmp_path / "big.pi"
    many = ", ".join(["z"] * values)
    spec.write_text(Path("examples/platoon/platoon.pi").read_text(encoding="utf-8")
                    + f"\nbehavior Spare {{\n    Spare = (new z)('z<{many}> . Spare)\n}}\n"
                    "role Spare : LeaderHA\n", encoding="utf-8")
    path = _scenario(tmp_path, "[can.security]\n" + can, 1.0)
    path.write_text(path.read_text(encoding="utf-8").replace(
        os.path.abspath("examples/platoon/platoon.pi"), str(spec)), encoding="utf-8")
    diags = Diagnostics()
    got = prepare(str(path), diags, SourceMap())
    if fits:
        assert got is not None, [d.message for d in diags]
        return
    assert got is None
    (d,) = [d for d in diags if d.code == "S0003"]
    assert "more than a CAN FD frame's 64" in d.message
    assert d.span.line == path.read_text().splitlines().index(
        can.splitlines()[0] if can else "[can.security]") + 1


@pytest.mark.parametrize("can, message", [
    ('security = "rot13"\n', "unknown security scheme `rot13`"),
    ('security = 3\n', "`can.security` must be"),
    ('[can.security]\nsecret = "zz"\n', "is not hex digits"),
    ('[can.security]\nsecret = "00"\n', "has 1 bytes; a key has at least 16"),
    ('[can.security]\nmac_bytes = 2\n', "`can.security.mac_bytes` must be between 3 and 16"),
    ('[can.security]\nwindow_s = 5.0\n', "`can.security.window_s` must be"),
    ('[can.security]\nkeys = { 4096 = "00" }\n', "is not a group number"),
    ('[[can.attacks]]\nkind = "dos"\n', "unknown attack `dos`"),
    ('[[can.attacks]]\nkind = "flood"\nrate_hz = 0\n', "`can.attacks.rate_hz` must be > 0"),
])
def test_bad_security_tables_are_diagnosed(can: str, message: str, tmp_path: Path) -> None:
    diags = Diagnostics()
    assert prepare(str(_scenario(tmp_path, can)), diags, SourceMap()) is None
    assert any(message in d.message and d.code == "S0003" for d in diags), \
        [d.message for d in diags]


@pytest.mark.parametrize("secured", [True, False])
def test_a_flood_repeats_its_frames_only_where_each_is_refused_anyway(secured: bool) -> None:
    from picc.can.codegen import load_interface
    from picc.can.simbus import SimBus
    from picc.sim.attacks import FLOOD_POOL, Attack, Attacker
    from tests.can.can_harness import platoon

    codec = load_interface(platoon(), "platoon")
    sec = Security(KEY) if secured else None
    bus = SimBus(500_000)
    heard: list[tuple[int, bytes]] = []
    bus.add_listener(lambda m: heard.append((m.arbitration_id, bytes(m.data))))
    rx = bus.endpoint(1, codec, security=sec)
    att = Attacker(bus, codec, [Attack("flood", rate_hz=500.0)], sec, {1, 2}, seed=5)
    for k in range(300):                                 # 3 s: 1,500 frames
        att.step(k * 0.01, (k + 1) * 0.01)
        bus.advance((k + 1) * 0.01)
        rx.poll((k + 1) * 0.01)
    bus.advance(4.0)
    rx.poll(4.0)
    n = len(heard)
    assert att.injected["flood"] == n and 1499 <= n <= 1501     # 500/s for 3 s
    assert {i & 0xFF for i, _ in heard}.isdisjoint({1, 2}) and len({i & 0xFF for i, _ in heard}) > 200
    assert rx.stats.frames_received == n
    if secured:
        # made anew until FLOOD_POOL, then those again (drawn at random): each refused
        assert len(set(heard[:FLOOD_POOL])) == FLOOD_POOL
        assert set(heard[FLOOD_POOL:]) <= set(heard[:FLOOD_POOL])
        assert len(set(heard[FLOOD_POOL:])) > 300
        assert sum(rx.stats.dropped.values()) == n
        assert set(rx.stats.dropped) <= {"auth_mac", "auth_stale"}
    else:
        assert len(set(heard)) > n - 10                  # every frame made anew
