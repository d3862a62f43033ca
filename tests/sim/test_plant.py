"""The plant: RK4 at 10 ms against a fine-step reference, limits, no reversing."""

from __future__ import annotations

import numpy as np

from picc.sim import plant
from picc.sim.cars import CATALOGUE


def _fleet():
    cars = [CATALOGUE["prius"], CATALOGUE["x5"], CATALOGUE["czero"]]
    P = plant.PlantParams.of(cars)
    X = plant.initial_state(np.array([0.0, 20.0, 40.0]), np.array([0.0, 3.5, 7.0]),
                            np.array([20.0, 25.0, 15.0]), np.array([0.0, 0.05, -0.02]))
    return P, X


def _drive(P, X, dt, T):
    """Commands that change every 0.1 s (as the loop's would), held within."""
    integ = plant.Integrator(P)
    steps_per_cmd = round(0.1 / dt)
    k = 0
    for c in range(round(T / 0.1)):
        t = c * 0.1
        a_cmd = np.array([1.5 * np.sin(0.5 * t), -2.0 * np.cos(0.3 * t), 0.8])
        steer = np.array([0.02 * np.sin(0.7 * t), -0.015, 0.03 * np.cos(0.4 * t)])
        a_t, d_t, _ = plant.saturate(a_cmd, steer, P)
        for _ in range(steps_per_cmd):
            X = integ.step(X, a_t, d_t, dt)
            k += 1
    return X


def test_rk4_10ms_matches_a_fine_step_reference() -> None:
    P, X0 = _fleet()
    coarse = _drive(P, X0.copy(), 0.01, 10.0)
    fine = _drive(P, X0.copy(), 0.0001, 10.0)
    pos_err = np.hypot(coarse[plant.X_] - fine[plant.X_], coarse[plant.Y_] - fine[plant.Y_])
    assert pos_err.max() < 1e-4, pos_err             # metres, after 10 s and ~250 m
    assert np.abs(coarse[plant.V] - fine[plant.V]).max() < 1e-5
    assert np.abs(coarse[plant.PSI] - fine[plant.PSI]).max() < 1e-6
    # and the error really is the step's: Euler-sized steps would be far off
    euler_like = _drive(P, X0.copy(), 0.05, 10.0)
    assert np.hypot(euler_like[0] - fine[0], euler_like[1] - fine[1]).max() > pos_err.max()


def test_straight_drive_is_exact_and_accel_lag_is_first_order() -> None:
    car = CATALOGUE["prius"]
    P = plant.PlantParams.of([car])
    X = plant.initial_state(np.zeros(1), np.zeros(1), np.array([10.0]), np.zeros(1))
    X = plant.integrate(X, np.array([1.0]), np.zeros(1), P, 0.01, 100)   # 1 s
    tau = car.accel_lag_s
    a_exact = 1.0 - np.exp(-1.0 / tau)
    assert abs(X[plant.A, 0] - a_exact) < 1e-6
    v_exact = 10.0 + 1.0 - tau * (1 - np.exp(-1.0 / tau))
    assert abs(X[plant.V, 0] - v_exact) < 1e-6
    assert X[plant.Y_, 0] == 0.0 and X[plant.PSI, 0] == 0.0


def test_limits_clip_commands_and_cars_never_reverse() -> None:
    czero = CATALOGUE["czero"]
    P = plant.PlantParams.of([czero])
    a, d, sat = plant.saturate(np.array([-20.0]), np.array([2.0]), P)
    assert a[0] == -czero.brake_max_m_s2 and d[0] == czero.steer_max_rad and sat[0]
    a, _, sat = plant.saturate(np.array([1.0]), np.array([0.0]), P)
    assert a[0] == 1.0 and not sat[0]
    X = plant.initial_state(np.zeros(1), np.zeros(1), np.array([5.0]), np.zeros(1))
    X = plant.integrate(X, np.array([-czero.brake_max_m_s2]), np.zeros(1), P, 0.01, 500)
    assert X[plant.V, 0] == 0.0 and X[plant.A, 0] >= 0.0
    stopped_at = X[plant.X_, 0]
    X = plant.integrate(X, np.array([-5.0]), np.zeros(1), P, 0.01, 100)
    assert X[plant.X_, 0] == stopped_at


def test_steering_rate_is_limited() -> None:
    car = CATALOGUE["prius"]
    P = plant.PlantParams.of([car])
    X = plant.initial_state(np.zeros(1), np.zeros(1), np.array([10.0]), np.zeros(1))
    X = plant.integrate(X, np.zeros(1), np.array([0.5]), P, 0.01, 50)      # 0.5 s
    assert abs(X[plant.DELTA, 0] - car.steer_rate_max_rad_s * 0.5) < 1e-9
