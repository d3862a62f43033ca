"""The car catalogue holds the reference page's figures
(docs/sources.md, "The three cars")."""

from __future__ import annotations

import pytest

from picc.sim.cars import CATALOGUE, STEER_CAP_RAD, lookup


@pytest.mark.parametrize("name, wheelbase, length, width, mass, zero_to_100", [
    ("prius", 2.8, 4.30, 1.70, 1805 + 4 * 8, 10.7),
    ("x5", 2.995, 4.56, 1.73, 2000 + 4 * 30, 7.0),
    ("czero", 2.55, 3.35, 1.50, 1200 + 2 * 5 + 2 * 6, 17.5),
])
def test_reference_figures(name, wheelbase, length, width, mass, zero_to_100) -> None:
    car = CATALOGUE[name]
    assert car.wheelbase_m == wheelbase
    assert car.length_m == length and car.width_m == width
    assert car.mass_kg == mass
    assert car.accel_max_m_s2 == pytest.approx(27.7778 / zero_to_100, rel=1e-4)
    assert car.rear_overhang_m + car.wheelbase_m < car.length_m


def test_mean_accelerations_and_brakes() -> None:
    assert CATALOGUE["prius"].accel_max_m_s2 == pytest.approx(2.60, abs=0.005)
    assert CATALOGUE["x5"].accel_max_m_s2 == pytest.approx(3.97, abs=0.005)
    assert CATALOGUE["czero"].accel_max_m_s2 == pytest.approx(1.59, abs=0.005)
    # "100→0 km/h in 36.5 m" ≈ 10.6 m/s²
    assert CATALOGUE["x5"].brake_max_m_s2 == pytest.approx(10.6, abs=0.05)
    # the C-Zero's smaller brakeCoefficient (580 vs the default 700)
    assert CATALOGUE["czero"].brake_max_m_s2 < 8.0 < CATALOGUE["prius"].brake_max_m_s2


def test_steering_caps() -> None:
    assert CATALOGUE["czero"].steer_max_rad == 0.631
    assert CATALOGUE["prius"].steer_max_rad == CATALOGUE["x5"].steer_max_rad == STEER_CAP_RAD < 1.0


def test_lookup_aliases() -> None:
    assert lookup("Toyota_Prius") is CATALOGUE["prius"]
    assert lookup("c-zero") is CATALOGUE["czero"]
    assert lookup("trabant") is None
