"""examples/platoon/flaw.toml: the paper's flaw in the simulator -- two
joiners choose the same follower, one join completes and the other is stuck."""

from __future__ import annotations

from functools import cache

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import Result, run
from picc.sim.prepare import prepare

FLAW = "examples/platoon/flaw.toml"


@cache
def _run() -> Result:
    diags = Diagnostics()
    out = prepare(FLAW, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    return run(*out)


def test_both_joiners_choose_the_same_follower() -> None:
    r = _run()
    f2 = r.names.index("F2")
    joins = {r.names[j.joiner]: j for j in r.joins}
    assert set(joins) == {"J1", "J2"}
    for j in joins.values():
        assert j.picked == f2
        # each asked about F1 and F2 and was told True for F2 only
        assert [(r.names[k], ok) for _, k, ok in j.answers] == [("F1", False), ("F2", True)]


def test_one_join_completes_and_the_other_waits_for_ever() -> None:
    r = _run()
    s = report.summary(r)
    assert s["joins"] == {"requested": 2, "completed": 1, "aborted": 0, "unfinished": 1}
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    j1, j2 = (r.names.index(n) for n in ("J1", "J2"))
    done = {r.names[j.joiner]: j for j in r.joins}
    assert done["J1"].completed and done["J1"].merge_at is not None
    # J2 aligned (it reached WaitForSpace) but never gets merge_start
    assert done["J2"].wait_at is not None and done["J2"].merge_at is None
    assert r.final_roles[j1] == "Follower" and r.final_roles[j2] == "Joiner"
    assert r.final_modes[j2] == "WaitForSpace"
    assert done["J2"].wait_at < r.sim_time_s - 20.0    # stuck for more than 20 s
    # the follower ends behind J1, with J2's id in its leader register
    f2 = r.names.index("F2")
    assert r.names[r.final_leaders[f2]] == "J2"
    y, s_pos = r.trace.cols["y"][-1], r.trace.cols["s"][-1]
    lane = r.scenario.road.lane_width_m
    assert abs(y[j1]) < 0.2 and abs(y[f2]) < 0.2 and abs(y[j2] - lane) < 0.2
    assert s_pos[j1] > s_pos[f2] and abs(s_pos[j1] - s_pos[j2]) < 1.0


def test_the_flaw_scenario_repeats_with_the_same_seed() -> None:
    a = report.summary(_run())["trace_sha256"]
    diags = Diagnostics()
    out = prepare(FLAW, diags, SourceMap())
    assert out is not None
    assert report.summary(run(*out))["trace_sha256"] == a
