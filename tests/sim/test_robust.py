"""The robust platoon protocol (examples/platoon/robust.pi) in the simulator:
its shipped scenarios, joins that complete, joins that abort on both sides,
the gap a follower opened closing again -- and never a collision."""

from __future__ import annotations

from functools import cache

import numpy as np

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import report
from picc.sim.loop import Result, run
from picc.sim.prepare import prepare

GAP_TOLERANCE_M = 0.5       # "closed back to d_x": within eps_x of it
CLOSE_WITHIN_S = 20.0       # after the follower's abort


@cache
def _run(path: str) -> Result:
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    sc, ctl = out
    return run(sc, ctl)


def _completed_in_order(r: Result) -> None:
    s = report.summary(r)
    assert s["joins"] == {"requested": 4, "completed": 4, "aborted": 0, "unfinished": 0}
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    assert [j["merges_in_front_of"] for j in s["per_join"]] == ["F1", "F2", "F3", "F4"]
    assert [j["leader_at_end"] for j in s["per_join"]] == ["L", "F1", "F2", "F3"]
    for j in s["per_join"]:
        f = r.names.index(j["merges_in_front_of"])
        assert r.names[r.final_leaders[f]] == j["joiner"]


def test_robust_homogeneous_experiment_completes_every_join() -> None:
    _completed_in_order(_run("examples/platoon/robust_homogeneous.toml"))


def test_robust_heterogeneous_experiment_completes_every_join() -> None:
    _completed_in_order(_run("examples/platoon/robust_heterogeneous.toml"))


def _mode_changes(r: Result, i: int) -> list[tuple[float, str]]:
    out, prev = [], None
    for t, modes in zip(r.trace.t, r.trace.mode):
        if modes[i] != prev:
            out.append((t, modes[i]))
            prev = modes[i]
    return out


def test_faulty_run_aborts_cleanly_on_both_sides() -> None:
    r = _run("examples/platoon/robust_faulty.toml")
    s = report.summary(r)
    assert s["joins"]["unfinished"] == 0 and s["collisions"] == 0
    assert s["events"] == [{"t_s": 10.0, "vehicle": "F3", "kind": "silent"}]
    gap, t = r.trace.array("gap"), np.array(r.trace.t)
    aborted = [j for j in s["per_join"] if j["status"] == "aborted"]
    assert {j["joiner"] for j in aborted} >= {"J3"}
    for j in aborted:
        # the joiner drives on in a lane of its own as a joiner
        i = r.names.index(j["joiner"])
        assert r.final_roles[i] == "Joiner" and r.final_modes[i] == "Drive"
        assert j["aborted_at_s"] is not None and j["aborted_at_s"] < r.sim_time_s
        # the follower it picked is back behind its old leader, the gap closed
        f = r.names.index(j["merges_in_front_of"])
        assert r.final_modes[f] == "Follow"
        assert r.names[r.final_leaders[f]] == j["expected_leader"]
        assert abs(gap[-1, f] - r.d_x[f]) < GAP_TOLERANCE_M
    # J3 and J4 each picked a place behind the silent F3: both abort; the
    # others complete
    assert [j["status"] for j in s["per_join"]].count("completed") == 4 - len(aborted)


def test_a_follower_that_goes_silent_while_opening_a_gap_closes_it(tmp_path) -> None:
    text = open("examples/platoon/robust_homogeneous.toml", encoding="utf-8").read()
    text = text.replace('spec = "robust.pi"', 'spec = "%s"' %
                        __import__("os").path.abspath("examples/platoon/robust.pi"))
    path = tmp_path / "silent.toml"
    path.write_text(text + '\n[[events]]\nt_s = 10.0\nvehicle = "F3"\nkind = "silent"\n',
                    encoding="utf-8")
    r = _run(str(path))
    s = report.summary(r)
    assert s["collisions"] == 0 and s["joins"]["unfinished"] == 0
    by = {j["joiner"]: j for j in s["per_join"]}
    assert by["J3"]["status"] == "aborted" and by["J3"]["phases"]["align_s"] is not None
    f3 = r.names.index("F3")
    changes = _mode_changes(r, f3)
    assert [m for _, m in changes] == ["Follow", "MakeSpace", "MergeStart", "Follow"]
    back = changes[-1][0]                       # its abort: following F2 again
    gap, t = r.trace.array("gap"), np.array(r.trace.t)
    assert gap[int(np.searchsorted(t, back)), f3] > r.d_x[f3] + 5.0    # it had opened a gap
    k = int(np.searchsorted(t, back + CLOSE_WITHIN_S))
    assert np.all(np.abs(gap[k:, f3] - r.d_x[f3]) < GAP_TOLERANCE_M)
    assert r.names[r.final_leaders[f3]] == "F2"


def test_same_seed_same_trace() -> None:
    path = "examples/platoon/robust_faulty.toml"
    diags = Diagnostics()
    sc, ctl = prepare(path, diags, SourceMap())
    assert report.trace_hash(run(sc, ctl)) == report.trace_hash(_run(path))
