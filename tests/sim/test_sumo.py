"""SUMO as the plant (``[scenario] plant = "sumo"``, docs/sumo.md): the paper's
homogeneous experiment on SUMO against the bundled bicycle model, the same
summary and trace fields, collisions, a curved road, and the errors."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report, sumo
from picc.sim.cars import CATALOGUE
from picc.sim.loop import Result, run
from picc.sim.prepare import prepare
from picc.sim.road import Road, Section

WHY = sumo.available()
needs_sumo = pytest.mark.skipif(WHY is not None, reason=WHY or "")
JOIN_TIME_S = 30.0
# docs/sumo.md, "How close to the bundled plant": the gap of every vehicle to the
# vehicle it follows, while both runs have it follow the same one
GAP_TOLERANCE_M = 0.1


def _prepared(path: str):
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    return out


@cache
def _run(path: str, plant: str, duration: float) -> Result:
    sc, ctl = _prepared(path)
    return run(replace(sc, plant=plant), ctl, duration_s=duration)


def _leader_gaps(r: Result) -> tuple[np.ndarray, np.ndarray]:
    """Per control period and vehicle: its gap to the vehicle its leader register
    names, along the road (front to rear), and that leader's index (−1: none)."""
    s = r.trace.array("s")
    ldr = np.array(r.trace.leader)
    front = np.array([v.car.front_m for v in r.scenario.vehicles])
    rear = np.array([v.car.rear_overhang_m for v in r.scenario.vehicles])
    j = np.where(ldr >= 0, ldr, 0)
    gap = (np.take_along_axis(s, j, 1) - rear[j]) - (s + front)
    return np.where(ldr >= 0, gap, np.nan), ldr


def _keys(x: object) -> object:
    if isinstance(x, dict):
        return {k: _keys(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_keys(v) for v in x[:1]]
    return None


@needs_sumo
def test_homogeneous_experiment_on_sumo_completes_its_joins_like_the_bundled_plant() -> None:
    path = "examples/platoon/homogeneous.toml"
    rs, rb = _run(path, "sumo", JOIN_TIME_S), _run(path, "bicycle", JOIN_TIME_S)
    s, b = report.summary(rs), report.summary(rb)
    assert s["plant"] == "sumo" and b["plant"] == "bicycle"
    assert s["joins"] == {"requested": 4, "completed": 4, "aborted": 0, "unfinished": 0}
    assert s["collisions"] == 0 and s["min_gap_m"] >= rs.scenario.floor_m
    assert [j["merges_in_front_of"] for j in s["per_join"]] == ["F1", "F2", "F3", "F4"]
    assert [j["leader_at_end"] for j in s["per_join"]] == ["L", "F1", "F2", "F3"]
    # the same protocol outcome: every join in the same order, within a second
    for js, jb in zip(s["per_join"], b["per_join"]):
        assert js["phases"]["total_s"] == pytest.approx(jb["phases"]["total_s"], abs=1.0)
    # the gaps agree with the bundled plant's within the documented tolerance
    gs, ls = _leader_gaps(rs)
    gb, lb = _leader_gaps(rb)
    same = (ls == lb) & (ls >= 0)
    assert same.mean() > 0.8                           # most of the run is comparable
    assert np.nanmax(np.abs(gs - gb)[same]) < GAP_TOLERANCE_M
    for vs, vb in zip(s["per_vehicle"], b["per_vehicle"]):
        if vb["min_gap_m"] is None:
            assert vs["min_gap_m"] is None
        else:
            assert vs["min_gap_m"] == pytest.approx(vb["min_gap_m"], abs=GAP_TOLERANCE_M)
    # the SUMO vehicles moved: lane changes into lane 0, speeds near 25 m/s
    d_end = rs.trace.array("d")[-1]
    assert np.all(np.abs(d_end) < 0.2)                 # everyone in lane 0 at the end
    assert np.all(np.abs(rs.trace.array("v")[-1] - 25.0) < 1.0)


@needs_sumo
def test_sumo_summary_and_trace_have_the_bundled_fields(tmp_path, capsys) -> None:
    outs = {}
    for plant in ("bicycle", "sumo"):
        out = tmp_path / plant
        assert main(["simulate", "examples/platoon/homogeneous.toml", "--plant", plant,
                     "--duration", "3", "--no-progress", "--out", str(out)]) == 0
        outs[plant] = out
    assert "on the sumo plant" in capsys.readouterr().out
    # nothing but the summary on stdout (libsumo prints a note when it is imported)
    assert main(["simulate", "examples/platoon/homogeneous.toml", "--plant", "sumo",
                 "--duration", "1", "--no-progress", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["plant"] == "sumo"
    a, b = (json.loads((outs[p] / "summary.json").read_text()) for p in ("bicycle", "sumo"))
    assert _keys(a) == _keys(b)
    ta, tb = ((outs[p] / "trace.csv").read_text().splitlines() for p in ("bicycle", "sumo"))
    assert ta[0] == tb[0] and len(ta) == len(tb)
    # SUMO has no steering angle: after the scenario's initial state (wheels
    # straight) the column is there and empty
    assert all(row.endswith(",") for row in tb[1 + 9:])
    assert not any(row.endswith(",") for row in ta[1:])
    for name in ("gap_speed.png", "lateral.png", "joins.png", "can.log"):
        assert (outs["sumo"] / name).stat().st_size > 0


@needs_sumo
def test_sumo_runs_are_repeatable() -> None:
    sc, ctl = _prepared("examples/platoon/homogeneous.toml")
    sc = replace(sc, plant="sumo")
    h = {report.trace_hash(run(sc, ctl, duration_s=4.0)) for _ in range(2)}
    assert len(h) == 1


@needs_sumo
def test_collisions_on_sumo_are_found_when_the_bundled_plant_finds_them() -> None:
    """Heterogeneous emergency braking: the C-Zeros (SUMO decel 7.46 m/s²) run
    into the X5s ahead on both plants at the same moments."""
    path = "examples/platoon/braking_heterogeneous.toml"
    cs = report.summary(_run(path, "sumo", 12.0))["collision_list"]
    cb = report.summary(_run(path, "bicycle", 12.0))["collision_list"]
    assert len(cb) >= 1 and [(c["a"], c["b"]) for c in cs] == [(c["a"], c["b"]) for c in cb]
    for x, y in zip(cs, cb):
        assert x["t_s"] == pytest.approx(y["t_s"], abs=0.05)


@needs_sumo
def test_sumo_network_follows_a_curved_road() -> None:
    """The edge's lanes lie where picc's road puts them, bends included, and a
    car cruising on SUMO keeps its lane through them."""
    from picc.sim import plant
    road = Road(2, 3.5, (Section(100), Section(300, 1 / 300), Section(200, -1 / 250)))
    cars = [CATALOGUE["x5"], CATALOGUE["czero"]]
    xy = [road.cartesian(20.0, 0.0), road.cartesian(20.0, 3.5)]
    X = plant.initial_state(np.array([p[0] for p in xy]), np.array([p[1] for p in xy]),
                            np.array([20.0, 20.0]), np.array([p[2] for p in xy]))
    p = sumo.SumoPlant(road, cars, [0, 1], X, 0.01, 30.0)
    try:
        import libsumo
        for lane in (0, 1):
            shape = np.array(libsumo.lane.getShape(f"{sumo.EDGE}_{lane}"))
            _, d, _, _ = road.frenet(shape[:, 0], shape[:, 1])
            assert np.max(np.abs(d - 3.5 * lane)) < 0.02
        worst = 0.0
        s = np.zeros(2)
        for _ in range(25 * 10):                       # 25 s in law periods of 0.1 s
            Xn, _ = p.advance(X, np.zeros((2, 2)), 0.01, 10)
            s, d, _, _ = road.frenet(Xn[0], Xn[1])
            worst = max(worst, float(np.max(np.abs(d - np.array([0.0, 3.5])))))
        assert s.min() > 500                           # through both bends
        assert worst < 0.15
        assert np.allclose(Xn[2], 20.0, atol=1e-6)     # a_cmd = 0 holds the speed
    finally:
        p.close()


@needs_sumo
def test_the_network_is_built_once_per_road(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PICC_CACHE_DIR", str(tmp_path / "cache"))
    road = Road(3, 3.2)
    first = sumo.build_network(road, -50.0, 900.0, str(tmp_path))
    assert first.startswith(str(tmp_path / "cache" / "sumo-nets"))

    def no_netconvert(*a, **kw):
        raise AssertionError("netconvert ran again")
    monkeypatch.setattr(sumo.subprocess, "run", no_netconvert)
    assert sumo.build_network(road, -50.0, 900.0, str(tmp_path)) == first
    with pytest.raises(AssertionError, match="ran again"):     # another road: built anew
        sumo.build_network(Road(2, 3.2), -50.0, 900.0, str(tmp_path))


def test_vehicle_types_carry_the_cars_figures() -> None:
    cars = list(CATALOGUE.values())
    root = ET.fromstring(sumo.vehicle_types(cars + cars[:1], 3))
    types = {t.get("id"): t for t in root.iter("vType")}
    assert set(types) == {"prius", "x5", "czero"}      # one per car, duplicates merged
    for car in cars:
        t = types[car.name]
        assert float(t.get("length")) == pytest.approx(car.length_m)
        assert float(t.get("accel")) == pytest.approx(car.accel_max_m_s2, rel=1e-5)
        assert float(t.get("decel")) == pytest.approx(car.brake_max_m_s2, rel=1e-5)
        assert float(t.get("emergencyDecel")) == pytest.approx(car.brake_max_m_s2, rel=1e-5)
        assert float(t.get("tauEngine")) == pytest.approx(car.accel_lag_s)
        assert t.get("carFollowModel") == "CC" and t.get("lanesCount") == "3"


def test_edge_shape_is_the_lanes_left_border_and_samples_bends() -> None:
    road = Road(3, 3.0, (Section(50), Section(100, 1 / 200)))
    pts = sumo.edge_shape(road, -100.0, 1000.0)
    s, d, _, _ = road.frenet(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    assert np.allclose(d, 2.5 * 3.0, atol=1e-6)         # (lanes − ½)·width left of d = 0
    assert s[0] == pytest.approx(-100.0) and s[-1] == pytest.approx(1000.0)
    assert len(pts) >= 100 / sumo.SHAPE_STEP_M          # the bend is sampled
    straight = sumo.edge_shape(Road(2, 3.5), 0.0, 500.0)
    assert len(straight) == 2


def _scenario(tmp_path, extra: str) -> tuple[int, str, int]:
    """The homogeneous experiment with ``extra`` after its seed: (exit code, path,
    the line of ``plant =``)."""
    import os
    text = Path("examples/platoon/homogeneous.toml").read_text().replace(
        'spec = "platoon.pi"', f'spec = "{os.path.abspath("examples/platoon/platoon.pi")}"')
    text = text.replace("seed = 1\n", "seed = 1\n" + extra, 1)
    path = tmp_path / "s.toml"
    path.write_text(text)
    line = text.splitlines().index(extra.splitlines()[0]) + 1
    return main(["simulate", str(path), "--duration", "1", "--no-progress"]), str(path), line


def test_unknown_plant_and_bad_sumo_options_are_located_errors(tmp_path, capsys) -> None:
    rc, path, line = _scenario(tmp_path, 'plant = "carla"\n[sumo]\nlane_change_s = -1\n'
                               'speed = 3\n')
    err = capsys.readouterr().err
    assert rc == 1
    assert f"{path}:{line}:" in err and "error[S0003]" in err and "`scenario.plant` must be" in err
    assert "`sumo.lane_change_s` must be > 0" in err
    assert "unknown key `sumo.speed`" in err


def test_missing_libsumo_says_how_to_install_it(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(sumo, "available", lambda: "the SUMO plant needs libsumo, which is "
                        "not installed: install it with pip install -e '.[sumo]'")
    rc, path, line = _scenario(tmp_path, 'plant = "sumo"\n')
    err = capsys.readouterr().err
    assert rc == 1 and "error[S0031]" in err and "pip install -e '.[sumo]'" in err
    assert f"{path}:{line}:" in err and "Traceback" not in err
    # and on the command line
    rc = main(["simulate", "examples/platoon/homogeneous.toml", "--plant", "sumo",
               "--duration", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "needs libsumo" in err and "Traceback" not in err


@needs_sumo
def test_a_start_off_the_lane_centre_cannot_go_to_sumo(tmp_path, capsys) -> None:
    rc, path, _line = _scenario(tmp_path, 'plant = "sumo"\n')
    assert rc == 0
    capsys.readouterr()
    text = Path(path).read_text().replace("s_m = 189.7\n", "s_m = 189.7\nd_m = 3.0\n")
    Path(path).write_text(text)
    assert main(["simulate", path, "--duration", "1", "--no-progress"]) == 1
    err = capsys.readouterr().err
    d_line = text.splitlines().index("d_m = 3.0") + 1
    assert f"{path}:{d_line}:" in err and "`J1` starts -0.5 m off its lane's centre" in err
    Path(path).write_text(text.replace('plant = "sumo"\n', ""))
    assert main(["simulate", path, "--duration", "1", "--no-progress", "--plant", "sumo"]) == 2
    assert "--plant sumo: `J1` starts -0.5 m off" in capsys.readouterr().err


def test_the_bundled_plant_stays_the_default() -> None:
    sc, _ = _prepared("examples/platoon/homogeneous.toml")
    assert sc.plant == "bicycle" and sc.sumo == {"lane_change_s": 5.0}
    assert not math.isnan(sc.sumo["lane_change_s"])
