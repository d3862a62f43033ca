"""Road geometry: Frenet projection and its inverse, lanes."""

from __future__ import annotations

import numpy as np
import pytest

from picc.sim.road import Road, Section


def test_curved_road_round_trip() -> None:
    road = Road(3, 3.5, (Section(100), Section(200, 1 / 300), Section(100), Section(150, -1 / 200)))
    for s, d in [(-20, 1.0), (50, 0.0), (150, 3.5), (250, -2.0), (320, 1.0), (420, 3.0), (600, 2.0)]:
        x, y, th = road.cartesian(s, d)
        fs, fd, fth, _ = road.frenet(np.array([x]), np.array([y]))
        assert fs[0] == pytest.approx(s, abs=1e-9)
        assert fd[0] == pytest.approx(d, abs=1e-9)
        assert fth[0] == pytest.approx(th, abs=1e-9)
    _, _, _, k = road.frenet(*[np.array([v]) for v in road.cartesian(200, 0)[:2]])
    assert k[0] == pytest.approx(1 / 300)


def test_straight_road_is_identity_and_lanes() -> None:
    road = Road(2, 3.5)
    s, d, th, k = road.frenet(np.array([10.0, 20.0]), np.array([0.3, 3.2]))
    assert list(s) == [10.0, 20.0] and list(d) == [0.3, 3.2] and not th.any() and not k.any()
    assert list(road.lane_of(np.array([-1.0, 1.7, 1.8, 9.0]))) == [0, 0, 1, 1]
    assert road.lane_centre(1) == 3.5
