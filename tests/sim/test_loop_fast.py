"""The loop's fast paths (one compiled call where the general path makes
several) compute what the general path does, bit for bit: the trace, the
summary, the CAN frames -- with collisions, a vehicle going silent (which
switches the fast path off while it is), a leave event, MPC, and beacons every
plant step or every law period."""

from __future__ import annotations

import dataclasses
import gc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim import loop, report
from picc.sim.prepare import prepare

TIMINGS = {"wall_time_s", "startup_s", "setup_s", "loop_s", "real_time_factor"}


def _runs(path: str, duration: float, monkeypatch: pytest.MonkeyPatch,
          **changes: Any) -> tuple[loop.Result, loop.Result]:
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    sc, ctl = out
    if changes:
        sc = dataclasses.replace(sc, **changes)
    fast = loop.run(sc, ctl, duration_s=duration, keep_frames=True)
    monkeypatch.setattr(loop, "FAST_PATHS", False)
    general = loop.run(sc, ctl, duration_s=duration, keep_frames=True)
    return fast, general


def _assert_same(a: loop.Result, b: loop.Result) -> None:
    assert a.trace.t == b.trace.t
    assert sorted(a.trace.cols) == sorted(b.trace.cols)
    for k in a.trace.cols:
        assert a.trace.array(k).tobytes() == b.trace.array(k).tobytes(), k
    assert (a.trace.mode, a.trace.role, a.trace.leader) == \
        (b.trace.mode, b.trace.role, b.trace.leader)
    sa, sb = report.summary(a), report.summary(b)
    for s in (sa, sb):
        for k in TIMINGS:
            s.pop(k, None)
    assert sa == sb
    assert a.metrics.collisions == b.metrics.collisions
    assert [(g, m.arbitration_id, bytes(m.data), m.timestamp) for g, m in a.can_frames] == \
        [(g, m.arbitration_id, bytes(m.data), m.timestamp) for g, m in b.can_frames]


@pytest.mark.parametrize("path, duration, changes", [
    ("examples/platoon/braking_heterogeneous.toml", 20.0, {}),     # two collisions, MPC
    ("examples/platoon/homogeneous.toml", 25.0, {}),               # every join
    ("examples/platoon/homogeneous.toml", 25.0, {"beacon_period_s": 0.05}),
    ("examples/platoon/homogeneous.toml", 10.0, {"beacon_period_s": 0.03}),   # no fast path
    ("examples/platoon/robust_silent_leader.toml", 14.0, {}),      # silent from 8 s
    ("examples/platoon/robust_leave.toml", 14.0, {}),              # leaves at 8 s
])
def test_the_fast_paths_compute_what_the_general_path_does(
        path: str, duration: float, changes: dict[str, Any],
        monkeypatch: pytest.MonkeyPatch) -> None:
    fast, general = _runs(path, duration, monkeypatch, **changes)
    _assert_same(fast, general)
    if "braking_heterogeneous" in path:
        assert fast.metrics.collisions                      # the touched branch ran


def test_a_pile_up_with_more_near_pairs_than_the_first_arrays_hold(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Thirty leaders stacked 0.3 m apart in one lane (a state no scenario file
    may start from, S0014, but a crash can reach): hundreds of pairs touch, more
    than the loop's pair and contact arrays first hold (4 n + 16); every
    touching pair is a collision, on the fast path as on the general one."""
    diags = Diagnostics()
    out = prepare("examples/platoon/homogeneous.toml", diags, SourceMap())
    assert out is not None
    sc, ctl = out
    v0 = next(v for v in sc.vehicles if v.role == "Leader")
    stack = [dataclasses.replace(v0, name=f"V{i}", address=v0.address + i, s_m=100.0 + 0.3 * i,
                                 speed_m_s=5.0) for i in range(30)]
    sc = dataclasses.replace(sc, vehicles=stack, events=[])
    fast = loop.run(sc, ctl, duration_s=1.0)
    monkeypatch.setattr(loop, "FAST_PATHS", False)
    general = loop.run(sc, ctl, duration_s=1.0)
    _assert_same(fast, general)
    pairs = {(a, b) for _, a, b in fast.metrics.collisions}
    length = v0.car.front_m + v0.car.rear_overhang_m
    want = {(i, j) for i in range(30) for j in range(i + 1, 30) if 0.3 * (j - i) < length}
    assert want <= pairs and len(want) > 4 * 30 + 16


def _fleet(tmp_path: Any, groups: list[int], *, transport: str = "can",
           events: str = "") -> str:
    """Platoons of six with four joiners each, one bus per platoon: the
    ``i``-th platoon in the file on bus ``groups[i]``."""
    spec = Path(__file__).resolve().parents[2] / "examples" / "platoon" / "platoon.pi"
    out = [(f'[scenario]\nname = "fleet"\nspec = "{spec}"\nduration_s = 25.0\nseed = 3\n'
            f'transport = "{transport}"\n'),
           "[road]\nlanes = 2\n", "[radio]\nrange_m = 300.0\nbeacon_period_s = 0.01\n",
           ('[defaults]\ncar = "prius"\nlaws = { g_x = "cruise", f_x = "pid", g_y = "lane", '
            'f_y = "lane" }\n')]
    for p, g in enumerate(groups):
        out.append(f'[[platoons]]\nname = "p{p}"\ns_m = {200.0 + 1000.0 * p}\nspeed_m_s = 25.0\n'
                   f"size = 6\nspacing_m = 10.0\njoiners = 4\ngroup = {g}\n")
    path = tmp_path / "fleet.toml"
    path.write_text("\n".join(out) + events, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("groups, transport, events, by_group", [
    ([0, 1, 2], "can", "", True),                  # every join, on three buses
    ([2, 0, 1], "can", "", False),                 # buses not in the vehicles' order
    ([0, 1, 1], "can", "", True),                  # two platoons share a bus
    ([0, 1, 2], "memory", "", True),               # nothing to advance
    ([0, 1, 2], "can", '\n[[events]]\nt_s = 4.0\nvehicle = "p1.0"\nkind = "silent"\n', True),
])
def test_a_control_period_group_by_group_is_the_same_as_all_controllers_then_all_buses(
        tmp_path: Any, groups: list[int], transport: str, events: str, by_group: bool,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Each group's controllers step, then its bus advances (while what they
    touched is in the caches), where the groups' vehicles are runs of indices
    in the buses' order; the reference steps every controller, then every bus.
    Trace, summary (joins, frames, π counts) and CAN frames are the same."""
    path = _fleet(tmp_path, groups, transport=transport, events=events)
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    sc, _ = out
    vgroups = np.array([v.group for v in sc.vehicles], dtype=np.int64)
    buses = {g: object() for g in set(groups)}
    blocks = loop._group_blocks(list(range(len(sc.vehicles))), vgroups, buses)
    assert (blocks is not None) == by_group
    if blocks is not None:                      # a block per bus, its vehicles' indices
        assert [b for _, b in blocks] == [buses[g] for g in sorted(buses)]
        assert [i for units, _ in blocks for i in units] == list(range(len(sc.vehicles)))
        assert all(vgroups[i] == g for (units, _), g in zip(blocks, sorted(buses)) for i in units)
    fast, general = _runs(path, 25.0, monkeypatch)
    _assert_same(fast, general)
    assert fast.messages_sent == general.messages_sent and fast.pi_stats == general.pi_stats
    assert fast.endpoint_stats == general.endpoint_stats
    if not events:
        assert all(j.completed for j in fast.joins)         # the joins' traffic ran


def test_the_setup_is_frozen_only_while_the_loop_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The garbage collector leaves the setup's objects alone during the loop
    and has them back after it, the trace unchanged; where something else
    froze objects before, the run leaves them (and the collector) as they were."""
    diags = Diagnostics()
    out = prepare("examples/platoon/homogeneous.toml", diags, SourceMap())
    assert out is not None
    sc, ctl = out
    seen: list[int] = []
    a = loop.run(sc, ctl, duration_s=3.0, progress=lambda t: seen.append(gc.get_freeze_count()))
    assert min(seen) > 1000 and gc.get_freeze_count() == 0
    gc.freeze()
    try:
        before = gc.get_freeze_count()
        seen.clear()
        b = loop.run(sc, ctl, duration_s=3.0,
                     progress=lambda t: seen.append(gc.get_freeze_count()))
        # nothing more frozen, nothing thawed (frozen objects freed do leave)
        assert before - 100 < min(seen) and max(seen) <= before
        assert before - 100 < gc.get_freeze_count() <= before
    finally:
        gc.unfreeze()
    monkeypatch.setattr(loop, "FREEZE_SETUP", False)
    seen.clear()
    c = loop.run(sc, ctl, duration_s=3.0, progress=lambda t: seen.append(gc.get_freeze_count()))
    assert set(seen) == {0}
    _assert_same(a, b)
    _assert_same(a, c)



def _with_and_without_idle_skip(path: str, duration: float, monkeypatch: pytest.MonkeyPatch
                                ) -> tuple[loop.Result, loop.Result]:
    diags = Diagnostics()
    out = prepare(path, diags, SourceMap())
    assert out is not None, [d.message for d in diags]
    sc, ctl = out
    skipping = loop.run(sc, ctl, duration_s=duration, keep_frames=True)
    monkeypatch.setattr(loop, "IDLE_SKIP", False)
    stepped = loop.run(sc, ctl, duration_s=duration, keep_frames=True)
    return skipping, stepped


def _attack_scenario(tmp_path: Any, can: str) -> str:
    text = Path("examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
    spec = Path("examples/platoon/platoon.pi").resolve()
    path = tmp_path / "attack.toml"
    path.write_text(text.replace('spec = "platoon.pi"', f'spec = "{spec}"') + "\n[can]\n" + can,
                    encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("case", ["fleet", "silent", "leave", "spoof", "replay", "flood"])
def test_idle_vehicles_not_stepped_give_the_run_of_every_vehicle_stepped(
        case: str, tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """A vehicle with nothing to do (steady loops, its endpoint quiet) is not
    stepped until something arrives for it or an event hits it, and its
    periods are counted as stepped: trace, summary, CAN frames, every
    vehicle's π and endpoint counters are those of the run that steps every
    vehicle every period -- after the joins, with a follower going silent and
    back or reaching its exit after them (an event wakes it), with forged
    frames arriving (a frame wakes it: offers spoofed, broadcasts replayed
    10 s later, without authentication; a flood that authentication refuses on the bus, which
    wakes nobody)."""
    duration = 25.0
    if case == "fleet":
        path = _fleet(tmp_path, [0, 1, 2])
    elif case == "silent":
        path = _fleet(tmp_path, [0, 1, 2], events=(
            '\n[[events]]\nt_s = 19.0\nvehicle = "p1.2"\nkind = "silent"\n'
            '\n[[events]]\nt_s = 21.0\nvehicle = "p1.2"\nkind = "resume"\n'))
    elif case == "leave":
        path = _fleet(tmp_path, [0, 1, 2], events=(
            '\n[[events]]\nt_s = 20.0\nvehicle = "p2.1"\nkind = "leave"\n'))
    elif case == "spoof":
        path = _attack_scenario(tmp_path, '[[can.attacks]]\nkind = "spoof_offer"\n')
    elif case == "replay":
        path = _attack_scenario(tmp_path, '[[can.attacks]]\nkind = "replay"\ndelay_s = 10.0\n')
    else:
        path = _attack_scenario(tmp_path, 'security = "hmac-sha256"\n[[can.attacks]]\n'
                                'kind = "flood"\nrate_hz = 50.0\n')
    skipping, stepped = _with_and_without_idle_skip(path, duration, monkeypatch)
    _assert_same(skipping, stepped)
    assert skipping.pi_stats == stepped.pi_stats
    assert skipping.endpoint_stats == stepped.endpoint_stats
    assert skipping.messages_sent == stepped.messages_sent
    assert skipping.messages_received == stepped.messages_received
    assert skipping.control_periods == stepped.control_periods
    # every join's record, phase by phase (a waiting joiner is skipped too)
    assert [vars(j) for j in skipping.joins] == [vars(j) for j in stepped.joins]
    # idle vehicles were skipped (else this compares a run with itself)
    assert stepped.idle_periods == 0
    assert skipping.idle_periods > 0


def test_a_trace_of_plant_states_reads_as_one_of_columns() -> None:
    """Trace.add_state (one copy of the state matrix a period, its rows named)
    gives the columns Trace.add gives for the same arrays -- read midway and
    at the end, the loop's arrays changed in place after each period."""
    rng = np.random.default_rng(5)
    rows = {"x": 0, "v": 2, "steer": 4}
    a = loop.Trace(rows=rows, extras=("s", "gap"))
    b = loop.Trace()
    state = rng.normal(size=(6, 7))
    s, gap = rng.normal(size=7), rng.normal(size=7)
    for p in range(9):
        a.add_state(0.1 * p, state, (s, gap))
        b.add(0.1 * p, x=state[0], v=state[2], steer=state[4], s=s, gap=gap)
        state[:] = rng.normal(size=state.shape)       # the loop's arrays change in place
        s[:] = rng.normal(size=7)
        if p == 4:                                     # read midway
            assert sorted(a.cols) == sorted(b.cols)
            assert all(a.array(k).tobytes() == b.array(k).tobytes() for k in b.cols)
    assert a.t == b.t and sorted(a.cols) == sorted(b.cols)
    for k in b.cols:
        assert a.array(k).shape == (9, 7)
        assert a.array(k).tobytes() == b.array(k).tobytes(), k
