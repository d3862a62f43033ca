"""The summary as people read it (``picc simulate`` without ``--json``): every
figure with its unit, no ``None``, plurals that agree, and a note for every
figure a reader should not miss (``report.remarks``)."""

from __future__ import annotations

import copy
import re
from functools import cache
from itertools import pairwise
from pathlib import Path

import pytest

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import run
from picc.sim.prepare import prepare

SPEC = Path("examples/platoon/platoon.pi").resolve()


def _scenario(tmp: Path, vehicles: str, name: str = "t") -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(f'[scenario]\nname = "{name}"\nspec = "{SPEC}"\nduration_s = 2.0\n'
                 '[defaults]\ncar = "prius"\nspeed_m_s = 20.0\n' + vehicles)
    return p


@cache
def _summary(path: str, duration: float | None = None) -> dict:
    diags = Diagnostics()
    prepared = prepare(path, diags, SourceMap())
    assert prepared is not None, [d.message for d in diags]
    sc, ctl = prepared
    return report.summary(run(sc, ctl, duration_s=duration))


ONE = '[[vehicles]]\nname = "L"\nrole = "Leader"\ns_m = 0.0\n'
TWO = ONE + '[[vehicles]]\nname = "F1"\nrole = "Follower"\nleader = "L"\ns_m = -14.3\n'


def test_a_one_car_run_reads_without_none_and_in_the_singular(tmp_path: Path) -> None:
    s = _summary(str(_scenario(tmp_path, ONE)))
    assert s["min_time_headway_s"] is None and s["min_gap_m"] is None     # nothing ahead
    out = report.text(s)
    assert "None" not in out
    first = out.splitlines()[0]
    assert ": 1 vehicle on the" in first
    assert "min gap none" in out and "min headway none" in out and "min TTC none" in out
    assert "1 bus at" in out and "bus(es)" not in out
    assert "CAN: no frames" in out            # no latency of frames that never were
    assert "joins:" not in out                # nobody asked to join: no line of zeros


def test_two_cars_in_the_plural_with_units_on_every_figure(tmp_path: Path) -> None:
    s = _summary(str(_scenario(tmp_path, TWO)))
    out = report.text(s)
    assert ": 2 vehicles on the" in out
    line = next(x for x in out.splitlines() if "min gap" in x and "collisions" in x)
    assert re.search(r"min gap [0-9.]+ m \(floor 2 m\); min headway [0-9.]+ s; "
                     r"min TTC ([0-9.]+ s|none)$", line), line


def test_the_table_has_a_unit_under_every_figure_but_the_ratio(tmp_path: Path) -> None:
    out = report.text(_summary(str(_scenario(tmp_path, TWO)))).splitlines()
    k = next(i for i, x in enumerate(out) if x.lstrip().startswith("vehicle "))
    head, units, rows = out[k], out[k + 1], out[k + 2:k + 4]
    expect = {"min gap": "[m]", "|e|max": "[m]", "ratio": "", "brake": "[m/s²]",
              "jerk": "[m/s³]", "sat": "[s]"}
    for name, unit in expect.items():
        end = head.index(name) + len(name)               # right-aligned columns
        if unit:
            assert units[:end].endswith(unit), (name, units)
        else:
            assert units[head.index(name):end].strip() == "", units
        for row in rows:                                 # each figure ends under its header
            assert row[end - 1] != " " and (end == len(row) or row[end] == " "), (name, row)


def test_the_homogeneous_runs_string_ratio_of_12_5_is_noted() -> None:
    s = _summary("examples/platoon/homogeneous.toml", 30.0)
    f4 = next(v for v in s["per_vehicle"] if v["name"] == "F4")
    assert f4["string_ratio"] >= report.STRING_RATIO_NOTE
    [note] = [n for n in s["notes"] if n.startswith("F4's largest spacing error")]
    assert f"{f4['string_ratio']:.1f} times its leader J4's" in note
    # the other followers stay under the threshold and get no such note
    others = [v["name"] for v in s["per_vehicle"] if v["string_ratio"] is not None
              and v["string_ratio"] < report.STRING_RATIO_NOTE]
    assert others and not [n for n in s["notes"] if any(n.startswith(f"{o}'s") for o in others)]
    assert f"  note: {note}" in report.text(s)


def test_every_figure_a_reader_should_notice_gets_a_note(tmp_path: Path) -> None:
    clean = _summary(str(_scenario(tmp_path, TWO)))
    assert report.remarks(clean) == []
    cases = {
        "collisions": lambda s: s.update(collisions=2, collision_list=[
            {"t_s": 4.5, "a": "L", "b": "F1"}, {"t_s": 5.0, "a": "L", "b": "F1"}]),
        "under the safety floor": lambda s: s.update(time_below_floor_s=1.25),
        "join was aborted": lambda s: s["per_join"].append({"joiner": "J", "status": "aborted"}),
        "did not finish": lambda s: s["per_join"].append({"joiner": "J", "status": "unfinished"}),
        "CAN frames lost": lambda s: s["can"].update(lost=3),
        "busiest 100 ms": lambda s: s["can"].update(max_bus_load=0.8),
        "QP failed": lambda s: s["mpc"].update(failures=4, solves=100),
        "had no answer": lambda s: s.update(unanswered_services=1),
    }
    for phrase, change in cases.items():
        s = copy.deepcopy(clean)
        change(s)
        notes = report.remarks(s)
        assert len(notes) == 1 and phrase in notes[0], (phrase, notes)
    # just under the thresholds: nothing
    s = copy.deepcopy(clean)
    s["can"]["max_bus_load"] = report.BUS_LOAD_NOTE
    s["per_vehicle"][1]["string_ratio"] = report.STRING_RATIO_NOTE - 0.01
    assert report.remarks(s) == []


SCENARIOS = sorted(p for p in Path("examples/platoon").glob("*.toml")
                   if "[campaign]" not in p.read_text(encoding="utf-8"))


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_no_shipped_scenario_prints_none(path: Path) -> None:
    """Every example run, joins aborted and frames lost included: no None, no
    unit after a missing figure."""
    out = report.text(_summary(str(path)))
    assert "None" not in out and "- s" not in out and "- m" not in out, out


def test_an_aborted_join_reads_without_none_and_says_where_it_was_going() -> None:
    s = _summary("examples/platoon/robust_faulty.toml")
    aborted = [j for j in s["per_join"] if j["status"] == "aborted"]
    assert aborted, "the faulty run aborts a join"
    for j in aborted:
        assert f"{j['joiner']}'s join was aborted" in "\n".join(s["notes"])
        line = next(x for x in report.text(s).splitlines() if f"join {j['joiner']}:" in x)
        phase = r"(-|\d+\.\d\d s)"
        assert re.search(rf"negotiate {phase}, align {phase}, wait {phase}, merge {phase};",
                         line), line
        assert re.search(r"leader (-|\w+) \(expected (-|\w+)\)", line), line
        assert "None" not in line


def _result(path: str):
    diags = Diagnostics()
    prepared = prepare(path, diags, SourceMap())
    assert prepared is not None
    return run(*prepared)


def test_the_join_timeline_stops_an_aborted_join_where_it_was_given_up() -> None:
    from picc.sim.plots import join_bars

    r = _result("examples/platoon/robust_faulty.toml")
    bars = join_bars(r)
    for row, jr in enumerate(r.joins):
        mine = [b for b in bars if b[0] == row]
        assert mine and mine[0][1] == 0.0                        # from the start of the run
        assert all(a[2] == b[1] for a, b in pairwise(mine))  # phase after phase
        last = mine[-1]
        if jr.aborted_at is not None:          # not drawn on as if still under way
            assert last[2] == jr.aborted_at and not last[4]
        elif jr.done_at is not None:
            assert last[2] == jr.done_at and last[3] == "merge" and not last[4]
    assert any(jr.aborted_at is not None for jr in r.joins)


def test_the_lateral_plot_names_who_ends_in_each_lane() -> None:
    from picc.sim.plots import lane_at_end

    r = _result("examples/platoon/robust_faulty.toml")
    centres = [float(r.scenario.road.lane_centre(k)) for k in range(r.scenario.road.lanes)]
    lanes = lane_at_end(r, centres)
    assert sorted(n for lane in lanes for n in lane) == sorted(r.names)   # everyone, once
    aborted = {r.names[j.joiner] for j in r.joins if j.aborted_at is not None}
    completed = {r.names[j.joiner] for j in r.joins if j.done_at is not None}
    assert aborted and aborted <= set(lanes[1])               # still beside the platoon
    assert completed and completed <= set(lanes[0]) and "L" in lanes[0]
