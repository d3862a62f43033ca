"""The robust platoon protocol (examples/platoon/robust.pi) in the simulator:
its shipped scenarios, joins that complete, joins that abort on both sides,
the gap a follower opened closing again -- and never a collision."""

from __future__ import annotations

import os
from functools import cache

import numpy as np
import pytest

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


def _changes(rows: list[list[str]], t: list[float], i: int) -> list[tuple[float, str]]:
    """When vehicle ``i``'s entry of a per-period trace column (modes, roles)
    changed, and to what (its first value at the first period)."""
    out, prev = [], None
    for tk, row in zip(t, rows):
        if row[i] != prev:
            out.append((tk, row[i]))
            prev = row[i]
    return out


def _mode_changes(r: Result, i: int) -> list[tuple[float, str]]:
    return _changes(r.trace.mode, r.trace.t, i)


def test_faulty_run_aborts_cleanly_on_both_sides() -> None:
    r = _run("examples/platoon/robust_faulty.toml")
    s = report.summary(r)
    assert s["joins"]["unfinished"] == 0 and s["collisions"] == 0
    assert s["events"] == [{"t_s": 10.0, "vehicle": "F3", "kind": "silent"}]
    gap = r.trace.array("gap")
    aborted = [j for j in s["per_join"] if j["status"] == "aborted"]
    assert {j["joiner"] for j in aborted} >= {"J3"}
    for j in aborted:
        # the joiner drives on in a lane of its own as a joiner
        i = r.names.index(j["joiner"])
        assert r.final_roles[i] == "Joiner" and r.final_modes[i] == "Drive"
        assert j["aborted_at_s"] is not None and j["aborted_at_s"] < r.sim_time_s
        f = r.names.index(j["merges_in_front_of"])
        if j["expected_leader"] == "F3":
            # its leader went silent: it took over as the leader of the vehicles
            # behind it, keeping its distance to the silent F3 by its range sensor
            assert (r.final_roles[f], r.final_modes[f]) == ("Leader", "Drive")
            assert gap[-1, f] > r.scenario.floor_m
            continue
        # the follower it picked is back behind its old leader, the gap closed
        assert r.final_modes[f] == "Follow"
        assert r.names[r.final_leaders[f]] == j["expected_leader"]
        assert abs(gap[-1, f] - r.d_x[f]) < GAP_TOLERANCE_M
    # J3 and J4 each picked a place behind the silent F3: both abort; the
    # others complete
    assert [j["status"] for j in s["per_join"]].count("completed") == 4 - len(aborted)


def _with(path: str, tmp_path, extra: str, seed: int = 1) -> str:
    """The shipped scenario ``path`` with ``extra`` TOML and a seed, in tmp_path."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    spec = os.path.abspath("examples/platoon/robust.pi")
    text = text.replace('spec = "robust.pi"', f'spec = "{spec}"')
    text = text.replace("seed = 1", f"seed = {seed}")
    text = text.replace("[safety]", extra + "\n[safety]")
    out = tmp_path / f"s{seed}.toml"
    out.write_text(text, encoding="utf-8")
    return str(out)


def test_a_follower_that_goes_silent_while_opening_a_gap_closes_it(tmp_path) -> None:
    path = _with("examples/platoon/robust_homogeneous.toml", tmp_path,
                 '[[events]]\nt_s = 10.0\nvehicle = "F3"\nkind = "silent"\n')
    r = _run(path)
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


@pytest.mark.parametrize("path", ["examples/platoon/robust_faulty.toml",
                                  "examples/platoon/robust_leave.toml",
                                  "examples/platoon/robust_handover.toml",
                                  "examples/platoon/robust_join_handover.toml"])
def test_same_seed_same_trace(path: str) -> None:
    diags = Diagnostics()
    sc, ctl = prepare(path, diags, SourceMap())
    assert report.trace_hash(run(sc, ctl)) == report.trace_hash(_run(path))


# ------------------------------------------------------------ leave, handover

def _role_at(r: Result, i: int) -> list[tuple[float, str]]:
    return _changes(r.trace.role, r.trace.t, i)


def _d_final(r: Result, name: str) -> float:
    return float(r.trace.array("d")[-1, r.names.index(name)])


LANE_TOL_M = 0.2            # "in the lane": within eps_y of its centre
LEAVE_WITHIN_S = 3.0        # three tries of 1 s each, without an answer


def test_a_follower_leaves_and_the_one_behind_closes_the_gap() -> None:
    r = _run("examples/platoon/robust_leave.toml")
    s = report.summary(r)
    assert s["events"] == [{"t_s": 8.0, "vehicle": "F2", "kind": "leave"}]
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    f2, f3 = r.names.index("F2"), r.names.index("F3")
    # the leaver: a lone vehicle in the next lane within the bound
    (_, first), (t1, solo) = _role_at(r, f2)
    assert (first, solo) == ("Follower", "Solo") and 8.0 < t1 <= 8.0 + LEAVE_WITHIN_S
    assert r.final_modes[f2] == "Away"
    assert abs(_d_final(r, "F2") - r.scenario.road.lane_width_m) < LANE_TOL_M
    # the one behind follows the leaver's leader, at d_x again
    assert r.names[r.final_leaders[f3]] == "F1"
    leaders = [row[f3] for row in r.trace.leader]
    t = np.array(r.trace.t)
    switched = t[next(k for k, ld in enumerate(leaders) if ld == r.names.index("F1"))]
    assert 8.0 < switched <= 8.0 + LEAVE_WITHIN_S
    gap = r.trace.array("gap")
    k = int(np.searchsorted(t, switched + CLOSE_WITHIN_S))
    assert np.all(np.abs(gap[k:, f3] - r.d_x[f3]) < GAP_TOLERANCE_M)
    # the others are untouched
    assert [r.names[r.final_leaders[r.names.index(n)]] for n in ("F1", "F4")] == ["L", "F3"]


def test_the_leader_hands_over_to_the_first_follower() -> None:
    r = _run("examples/platoon/robust_handover.toml")
    s = report.summary(r)
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    ld, f1 = r.names.index("L"), r.names.index("F1")
    assert [role for _, role in _role_at(r, ld)] == ["Leader", "Solo"]
    (_, was), (t_lead, now) = _role_at(r, f1)
    assert (was, now) == ("Follower", "Leader") and 8.0 < t_lead <= 8.0 + LEAVE_WITHIN_S
    assert r.final_modes[f1] == "Drive"
    assert abs(_d_final(r, "L") - r.scenario.road.lane_width_m) < LANE_TOL_M
    assert abs(_d_final(r, "F1")) < LANE_TOL_M
    # the rest of the platoon follows the new leader as before, at d_x
    gap = r.trace.array("gap")
    for name, ahead in (("F2", "F1"), ("F3", "F2"), ("F4", "F3")):
        i = r.names.index(name)
        assert r.final_roles[i] == "Follower" and r.names[r.final_leaders[i]] == ahead
        assert abs(gap[-1, i] - r.d_x[i]) < GAP_TOLERANCE_M


def test_a_silent_leader_is_replaced_after_its_beacons_stop() -> None:
    r = _run("examples/platoon/robust_silent_leader.toml")
    s = report.summary(r)
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    f1 = r.names.index("F1")
    (_, was), (t_lead, now) = _role_at(r, f1)
    # beacons are forgotten 1 s after they stop, then 3 s of silence
    assert (was, now) == ("Follower", "Leader") and 8.0 + 3.0 < t_lead <= 8.0 + 5.0
    assert r.final_roles[r.names.index("L")] == "Leader"        # it drives on, mute
    for name in ("F2", "F3", "F4"):
        assert r.final_roles[r.names.index(name)] == "Follower"


# ------------------------------------------------ a join during a leave, a handover

def test_a_leave_waits_for_the_join_in_front_of_the_leaver() -> None:
    r = _run("examples/platoon/robust_join_leave.toml")
    s = report.summary(r)
    assert s["events"] == [{"t_s": 4.0, "vehicle": "F2", "kind": "leave"}]
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    assert s["joins"] == {"requested": 1, "completed": 1, "aborted": 0, "unfinished": 0}
    (j,) = s["per_join"]
    assert (j["merges_in_front_of"], j["leader_at_end"]) == ("F2", "F1")
    f2, f3, jj = (r.names.index(n) for n in ("F2", "F3", "J"))
    # the leave wished at 4 s waits for the join: F2 opens the gap and lets J
    # in, and only then goes
    assert [m for _, m in _mode_changes(r, f2)] == [
        "Follow", "Leaving", "MakeSpace", "MergeStart", "Follow", "Leaving", "Away"]
    (_, _), (t_solo, solo) = _role_at(r, f2)
    (_, _), (t_follower, now) = _role_at(r, jj)
    assert (solo, now) == ("Solo", "Follower") and t_follower < t_solo
    assert t_solo <= t_follower + LEAVE_WITHIN_S
    assert abs(_d_final(r, "F2") - r.scenario.road.lane_width_m) < LANE_TOL_M
    # the one behind the leaver follows the leaver's leader: the joiner it let in
    assert r.names[r.final_leaders[f3]] == "J" and r.final_roles[f3] == "Follower"
    t, gap = np.array(r.trace.t), r.trace.array("gap")
    k = int(np.searchsorted(t, t_solo + CLOSE_WITHIN_S))
    assert np.all(np.abs(gap[k:, f3] - r.d_x[f3]) < GAP_TOLERANCE_M)
    assert abs(_d_final(r, "J")) < LANE_TOL_M and abs(_d_final(r, "F3")) < LANE_TOL_M


JOINER_PATIENCE_S = 45.0    # the joiner's wait for the go (Space in robust.pi)


def test_a_handover_during_a_join_behind_the_leader_calls_the_join_off() -> None:
    r = _run("examples/platoon/robust_join_handover.toml")
    s = report.summary(r)
    assert s["events"] == [{"t_s": 4.0, "vehicle": "L", "kind": "leave"}]
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    assert s["joins"] == {"requested": 1, "completed": 0, "aborted": 1, "unfinished": 0}
    ld, f1, jj = (r.names.index(n) for n in ("L", "F1", "J"))
    # the leader's three tries go unanswered (F1's handover waits for its
    # lock, held by the join session): it leaves as a lone vehicle
    (_, _), (t_solo, solo) = _role_at(r, ld)
    assert solo == "Solo" and 4.0 < t_solo <= 4.0 + LEAVE_WITHIN_S + 0.5
    # F1 had started to open the gap; the leader leaving its lane calls it
    # off, and F1 takes over once the session ends: never in another lane
    modes = [m for _, m in _mode_changes(r, f1)]
    assert modes[:2] == ["Follow", "MakeSpace"] and "MergeStart" not in modes
    assert (r.final_roles[f1], r.final_modes[f1]) == ("Leader", "Drive")
    (_, _), (t_lead, _) = _role_at(r, f1)
    assert t_lead <= t_solo + 5.0
    assert float(np.max(np.abs(r.trace.array("d")[:, f1]))) < 0.5
    # the rest of the platoon follows the new leader as before, at d_x
    gap = r.trace.array("gap")
    for name, ahead in (("F2", "F1"), ("F3", "F2"), ("F4", "F3")):
        i = r.names.index(name)
        assert r.final_roles[i] == "Follower" and r.names[r.final_leaders[i]] == ahead
        assert abs(gap[-1, i] - r.d_x[i]) < GAP_TOLERANCE_M
        assert abs(_d_final(r, name)) < LANE_TOL_M
    # the joiner, never told to merge, gives up after its wait and drives on
    # in its own lane
    (j,) = s["per_join"]
    t_aligned = next(tk for tk, m in _mode_changes(r, jj) if m == "WaitForSpace")
    assert t_aligned < t_lead < j["aborted_at_s"] <= t_aligned + JOINER_PATIENCE_S + 1.0
    assert (r.final_roles[jj], r.final_modes[jj]) == ("Joiner", "Drive")
    assert abs(_d_final(r, "J") - r.scenario.road.lane_width_m) < LANE_TOL_M


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
def test_a_leave_under_frame_loss_never_leaves_anyone_following_the_leaver(
        seed: int, tmp_path) -> None:
    path = _with("examples/platoon/robust_leave.toml", tmp_path,
                 '[can]\nfaults = [{ kind = "loss", probability = 0.3 }]\n', seed)
    r = _run(path)
    s = report.summary(r)
    assert s["collisions"] == 0 and s["min_gap_m"] >= r.scenario.floor_m
    f2, f3 = r.names.index("F2"), r.names.index("F3")
    assert r.final_roles[f2] == "Solo"
    # told (at least one of three broadcasts got through): it follows F1;
    # never told: it saw F2 leave its lane and leads the rest of the platoon
    if r.final_roles[f3] == "Follower":
        assert r.names[r.final_leaders[f3]] == "F1"
    else:
        assert (r.final_roles[f3], r.final_modes[f3]) == ("Leader", "Drive")
