"""Scenario events: a vehicle whose radio stops (silent), starts again (resume),
or goes off for an interval -- read, checked, run and reported."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import run
from picc.sim.prepare import prepare

HOMOGENEOUS = Path("examples/platoon/homogeneous.toml")


def _scenario(tmp_path: Path, events: str, duration: float = 30.0) -> Path:
    text = HOMOGENEOUS.read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"')
    text = text.replace("duration_s = 60.0", f"duration_s = {duration}")
    path = tmp_path / "events.toml"
    path.write_text(text + "\n" + events, encoding="utf-8")
    return path


def _prepared(path: Path):
    diags = Diagnostics()
    out = prepare(str(path), diags, SourceMap())
    return out, diags


def test_a_joiner_silent_from_the_start_never_joins_and_nothing_else_breaks(tmp_path) -> None:
    path = _scenario(tmp_path, '[[events]]\nt_s = 0.0\nvehicle = "J2"\nkind = "silent"\n')
    (sc, ctl), _ = _prepared(path)
    r = run(sc, ctl)
    s = report.summary(r)
    assert s["events"] == [{"t_s": 0.0, "vehicle": "J2", "kind": "silent"}]
    by = {j["joiner"]: j for j in s["per_join"]}
    # J2's one broadcast went into a dead radio: nobody answered it
    assert by["J2"]["status"] != "completed" and by["J2"]["role_at_end"] == "Joiner"
    assert by["J2"]["join_ok_answers"] == [] or all(
        a["vehicle"] != "F2" for a in by["J2"]["join_ok_answers"])
    assert [by[j]["status"] for j in ("J1", "J3", "J4")] == ["completed"] * 3
    assert s["collisions"] == 0
    j2 = r.names.index("J2")
    assert r.messages_received[j2] == 0 and r.sent_while_silent[j2] == r.messages_sent[j2] > 0
    assert s["pi"]["sent_while_silent"] == r.messages_sent[j2]


def test_a_follower_silent_mid_join_leaves_its_joiner_waiting(tmp_path) -> None:
    # F3 answered J3's request and is opening a gap when its radio stops: the
    # paper's protocol has no timeout, so J3 waits for good (and, with the
    # beacons of F3 gone, the manoeuvre around it is not safe either: the
    # motivating failure for the robust protocol)
    path = _scenario(tmp_path, '[[events]]\nt_s = 3.0\nvehicle = "F3"\nkind = "silent"\n')
    (sc, ctl), _ = _prepared(path)
    s = report.summary(run(sc, ctl))
    by = {j["joiner"]: j for j in s["per_join"]}
    assert by["J3"]["merges_in_front_of"] == "F3"
    assert by["J3"]["status"] == "unfinished" and by["J3"]["role_at_end"] == "Joiner"
    assert by["J1"]["status"] == by["J2"]["status"] == "completed"


def test_a_short_silence_is_repaired_by_the_can_layer(tmp_path) -> None:
    # J2's radio is off from 1 s to 3 s, while its follower answers: the CAN
    # layer retransmits (it gives up only after 5 s), so the join is late but
    # completes
    path = _scenario(tmp_path, '[[events]]\nt_s = 1.0\nvehicle = "J2"\nkind = "silent"\n'
                     'duration_s = 2.0\n')
    (sc, ctl), _ = _prepared(path)
    assert [(e.t_s, e.kind) for e in sc.events] == [(1.0, "silent"), (3.0, "resume")]
    s = report.summary(run(sc, ctl))
    assert [(e["t_s"], e["kind"]) for e in s["events"]] == [(1.0, "silent"), (3.0, "resume")]
    by = {j["joiner"]: j for j in s["per_join"]}
    assert s["joins"]["completed"] == 4 and s["collisions"] == 0
    assert by["J2"]["phases"]["negotiate_s"] > 3.0 > by["J1"]["phases"]["negotiate_s"]


def test_same_events_same_trace(tmp_path) -> None:
    path = _scenario(tmp_path, '[[events]]\nt_s = 2.0\nvehicle = "F3"\nkind = "silent"\n'
                     '[[events]]\nt_s = 6.0\nvehicle = "F3"\nkind = "resume"\n', duration=12.0)
    (sc, ctl), _ = _prepared(path)
    a, b = run(sc, ctl), run(sc, ctl)
    assert report.trace_hash(a) == report.trace_hash(b)
    assert report.summary(a)["pi"] == report.summary(b)["pi"]


@pytest.mark.parametrize("events, code, what", [
    ('[[events]]\nt_s = 1.0\nvehicle = "Z9"\nkind = "silent"\n', "S0016", "no vehicle named `Z9`"),
    ('[[events]]\nt_s = 1.0\nvehicle = "F1"\nkind = "mute"\n', "S0003", "unknown event `mute`"),
    ('[[events]]\nt_s = -1.0\nvehicle = "F1"\nkind = "silent"\n', "S0003", "t_s"),
    ('[[events]]\nt_s = 99.0\nvehicle = "F1"\nkind = "silent"\n', "S0003", "after the end"),
    ('[[events]]\nvehicle = "F1"\nkind = "silent"\n', "S0002", "missing key `events"),
    ('[[events]]\nt_s = 1.0\nvehicle = "F1"\nkind = "resume"\nduration_s = 2.0\n', "S0003",
     "goes with kind"),
    ('[[events]]\nt_s = 1.0\nvehicle = "F1"\nkind = "silent"\nduration_s = 0\n', "S0003",
     "duration_s"),
    ('[[events]]\nt_s = "soon"\nvehicle = "F1"\nkind = "silent"\n', "S0003", "must be a number"),
    ('[events]\nt_s = 1.0\n', "S0003", "array of tables"),
    ('[[events]]\nt_s = 1.0\nvehicle = "F1"\nkind = "silent"\nwhen = 2\n', "S0004", "when"),
])
def test_bad_events_are_clear_errors(tmp_path, events: str, code: str, what: str) -> None:
    path = _scenario(tmp_path, events)
    out, diags = _prepared(path)
    assert out is None
    got = [(d.code, d.message) for d in diags]
    assert any(c == code and what in m for c, m in got), got
    for d in diags:
        assert d.span.path == str(path) and d.span.line >= 1


@pytest.mark.parametrize("beacon_s", [0.01, 0.03, 0.07, 0.2])
def test_every_vehicle_with_its_radio_on_beacons_every_beacon_period(tmp_path, beacon_s) -> None:
    """The loop visits only the plant steps with something to do (law periods,
    events, the beacons that are read) and counts the beacons of the steps it
    skips: the count is still one beacon per vehicle whose radio is on, every
    beacon period, with windows of silence starting and ending between law
    periods and between beacons."""
    events = ('[[events]]\nt_s = 1.333\nvehicle = "L"\nkind = "silent"\nduration_s = 2.017\n'
              '[[events]]\nt_s = 2.5\nvehicle = "J3"\nkind = "silent"\n'
              '[[events]]\nt_s = 4.071\nvehicle = "J3"\nkind = "resume"\n')
    path = _scenario(tmp_path, events, duration=5.0)
    path.write_text(path.read_text(encoding="utf-8").replace(
        "beacon_period_s = 0.01", f"beacon_period_s = {beacon_s}"), encoding="utf-8")
    (sc, ctl), _ = _prepared(path)
    r = run(sc, ctl)
    dt = sc.plant_dt_s
    k_bcn = round(beacon_s / dt)
    windows = {"L": (1.333, 1.333 + 2.017), "J3": (2.5, 4.071)}
    expected = 0
    for k in range(0, r.plant_steps + 1, k_bcn):
        t = k * dt + 1e-9
        expected += len(sc.vehicles) - sum(a <= t < b for a, b in windows.values())
    assert r.beacons_sent == expected
    assert [(round(t, 2), r.names[v], kind) for t, v, kind in r.events] == [
        (1.34, "L", "silent"), (2.5, "J3", "silent"), (3.35, "L", "resume"),
        (4.08, "J3", "resume")]
