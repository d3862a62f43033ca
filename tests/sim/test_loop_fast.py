"""The loop's fast paths (one compiled call where the general path makes
several) compute what the general path does, bit for bit: the trace, the
summary, the CAN frames -- with collisions, a vehicle going silent (which
switches the fast path off while it is), a leave event, MPC, and beacons every
plant step or every law period."""

from __future__ import annotations

import dataclasses
from typing import Any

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
