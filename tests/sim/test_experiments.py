"""The paper's two experiments (Section 5) with the generated controllers in
the loop over the CAN SimBus, and Plexe's braking and sinusoidal manoeuvres."""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import Result, run
from picc.sim.prepare import prepare

JOIN_TIME_S = 30.0          # every join of both experiments is over by ~22 s


def _prepared(path: str):
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    return out


@cache
def _run(path: str, duration: float, seed: int | None = None) -> Result:
    sc, ctl = _prepared(path)
    return run(sc, ctl, duration_s=duration, seed=seed)


def _check_joins(r: Result) -> dict:
    s = report.summary(r)
    assert s["joins"] == {"requested": 4, "completed": 4, "aborted": 0, "unfinished": 0}
    assert s["collisions"] == 0
    assert s["min_gap_m"] >= r.scenario.floor_m
    assert s["time_below_floor_s"] == 0
    names = r.names
    picked = []
    for j in s["per_join"]:
        assert j["status"] == "completed" and j["role_at_end"] == "Follower"
        assert j["leader_at_end"] == j["expected_leader"] is not None
        picked.append(j["merges_in_front_of"])
        # the follower it merged in front of now follows it
        f = names.index(j["merges_in_front_of"])
        assert names[r.final_leaders[f]] == j["joiner"]
        assert all(v is not None and v > 0 for v in j["phases"].values())
        assert j["peak_gap_opened_m"] > 2 * r.d_x[f] and j["messages_used"] > 0
    assert picked == ["F1", "F2", "F3", "F4"]                # distinct followers
    assert [j["expected_leader"] for j in s["per_join"]] == ["L", "F1", "F2", "F3"]
    assert s["can"]["frames"] > 0 and 0 < s["can"]["max_bus_load"] < 0.7
    return s


def test_homogeneous_experiment() -> None:
    r = _run("examples/platoon/homogeneous.toml", JOIN_TIME_S)
    s = _check_joins(r)
    assert {v["car"] for v in s["per_vehicle"]} == {"prius"}
    assert {v["laws"]["f_x"] for v in s["per_vehicle"]} == {"pid"}


def test_heterogeneous_experiment() -> None:
    r = _run("examples/platoon/heterogeneous.toml", JOIN_TIME_S)
    s = _check_joins(r)
    cars = [v["car"] for v in s["per_vehicle"]]
    assert (cars.count("x5"), cars.count("czero"), cars.count("prius")) == (4, 3, 2)
    laws = [v["laws"]["f_x"] for v in s["per_vehicle"]]
    assert (laws.count("pid"), laws.count("mpc")) == (3, 6)
    assert r.mpc_solves > 0 and r.mpc_failures == 0


@pytest.mark.parametrize("path", ["examples/platoon/homogeneous.toml",
                                  "examples/platoon/heterogeneous.toml"])
def test_same_seed_same_trace(path: str) -> None:
    a = _run(path, JOIN_TIME_S)
    sc, ctl = _prepared(path)
    b = run(sc, ctl, duration_s=JOIN_TIME_S)
    assert report.trace_hash(a) == report.trace_hash(b)
    assert report.trace_csv(a) == report.trace_csv(b)
    assert len(a.trace.t) == round(JOIN_TIME_S / sc.control_period_s) + 1


def test_homogeneous_braking_8_m_s2_from_100_km_h() -> None:
    r = _run("examples/platoon/braking.toml", 20.0)
    s = report.summary(r)
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    lead = s["per_vehicle"][0]
    assert lead["peak_brake_m_s2"] == pytest.approx(8.0, abs=0.05)
    assert all(v["mode_at_end"] in ("Drive", "Follow") for v in s["per_vehicle"])
    assert r.trace.array("v")[-1].max() == 0.0                # everyone stopped
    assert s["notes"] == []


def test_heterogeneous_braking_names_the_car_that_cannot_keep_its_gap() -> None:
    r = _run("examples/platoon/braking_heterogeneous.toml", 20.0)
    s = report.summary(r)
    gap_notes = [n for n in s["notes"] if "could not keep its gap" in n]
    czero_notes = [n for n in gap_notes if "(czero)" in n]
    assert czero_notes, s["notes"]
    for n in czero_notes:
        assert "braking limit 7.46 m/s²" in n
    # every car that lost its gap behind an X5 is a C-Zero
    assert all("(czero)" in n or "lagged" in n for n in gap_notes)
    # the collisions they end in are noted as well
    assert any(n.startswith(f"{s['collisions']} collision") for n in s["notes"])


def test_sinusoidal_leader_speed_spacing_errors_per_follower() -> None:
    r = _run("examples/platoon/sinusoidal.toml", 30.0)
    s = report.summary(r)
    assert s["collisions"] == 0
    followers = s["per_vehicle"][1:]
    for v in followers:
        assert 0.0 < v["spacing_error_max_m"] < 2.0
        assert v["spacing_error_rms_m"] <= v["spacing_error_max_m"]
    ratios = [v["string_ratio"] for v in followers[1:]]
    assert all(x is not None and 0.5 < x < 1.5 for x in ratios), ratios


def test_joins_over_a_lossy_bus_and_scenario_cars(tmp_path) -> None:
    """20 % frame loss on the bus and a car type defined in the scenario.  The
    CAN layer repairs point-to-point loss, so every join whose follower heard
    the joiner's one broadcast completes; a broadcast is sent once and not
    repeated (the spec's 'b<x>), so a join whose follower missed it cannot start."""
    text = Path("examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"')
    text = text.replace("[safety]", '[can]\nfaults = [{ kind = "loss", probability = 0.2 }]\n\n'
                        '[cars.prius_plus]\nbase = "prius"\naccel_max_m_s2 = 3.0\n\n[safety]')
    text = text.replace('car = "prius"', 'car = "prius_plus"')
    path = tmp_path / "lossy.toml"
    path.write_text(text, encoding="utf-8")
    sc, ctl = _prepared(str(path))
    assert all(v.car.accel_max_m_s2 == 3.0 for v in sc.vehicles)
    r = run(sc, ctl, duration_s=JOIN_TIME_S + 10)
    s = report.summary(r)
    assert s["can"]["lost"] > 0 and s["collisions"] == 0
    expected = {"J1": "L", "J2": "F1", "J3": "F2", "J4": "F3"}
    heard = 0
    for j in s["per_join"]:
        answered = {a["vehicle"] for a in j["join_ok_answers"]}
        if j["merges_in_front_of"] in answered:
            heard += 1
            assert j["status"] == "completed"
            assert j["leader_at_end"] == expected[j["joiner"]]
        else:
            assert j["status"] == "unfinished" and j["role_at_end"] == "Joiner"
    assert heard >= 3


def test_memory_transport_gives_the_same_joins(tmp_path) -> None:
    """``scenario.transport = "memory"``: the runtime's in-memory transport in
    place of the CAN buses; the protocol's outcome is the same."""
    text = Path("examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"\n'
                        'transport = "memory"')
    path = tmp_path / "memory.toml"
    path.write_text(text, encoding="utf-8")
    sc, ctl = _prepared(str(path))
    s = report.summary(run(sc, ctl, duration_s=JOIN_TIME_S))
    assert s["can"]["buses"] == 0 and s["can"]["pi_messages"] > 0
    assert s["joins"]["completed"] == 4 and s["collisions"] == 0
    assert [j["leader_at_end"] for j in s["per_join"]] == ["L", "F1", "F2", "F3"]


def test_lossy_beacons_at_another_period_are_repeatable(tmp_path) -> None:
    """Beacons every 20 ms (not a divisor of the 50 ms law period), 30 % lost:
    the plant is then advanced beacon by beacon, the same seed gives the same
    trace, and the platoon copes: every join completes with no collision and
    no non-finite state (a car seen by the laser before any of its beacons
    arrived once fed NaN into the plant: docs/simulator.md, "Limits")."""
    text = Path("examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"')
    text = text.replace("beacon_period_s = 0.01", "beacon_period_s = 0.02\nbeacon_loss = 0.3")
    path = tmp_path / "lossy_beacons.toml"
    path.write_text(text, encoding="utf-8")
    sc, ctl = _prepared(str(path))
    assert (sc.beacon_period_s, sc.beacon_loss) == (0.02, 0.3)
    a = run(sc, ctl, duration_s=JOIN_TIME_S)
    b = run(sc, ctl, duration_s=JOIN_TIME_S)
    assert report.trace_hash(a) == report.trace_hash(b)
    s = report.summary(a)
    assert s["joins"]["requested"] == 4
    sent_max = len(sc.vehicles) * (round(JOIN_TIME_S / 0.02) + 1)
    assert 0.6 * sent_max < a.beacons_sent < 0.8 * sent_max
    for key in ("x", "y", "v"):
        assert np.isfinite(a.trace.array(key)).all(), key
    assert s["collisions"] == 0
    assert s["joins"]["completed"] == 4
