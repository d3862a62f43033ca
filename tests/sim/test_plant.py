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


def _random_fleet(seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    cars = [CATALOGUE[c] for c in rng.choice(["prius", "x5", "czero"], n)]
    P = plant.PlantParams.of(cars)
    X = np.vstack([rng.uniform(0, 300, n), rng.uniform(-5, 5, n), rng.uniform(0, 35, n),
                   rng.uniform(-0.5, 0.5, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-9, 3, n)])
    X[plant.V, :3] = [0.0, 0.01, 0.05]          # at or near standstill, braking
    X[plant.A, :3] = -5.0
    return rng, P, X


def test_compiled_kernel_matches_the_numpy_reference_on_random_states() -> None:
    for seed in range(5):
        rng, P, X = _random_fleet(seed)
        integ = plant.Integrator(P)
        n = X.shape[1]
        a_t, d_t, _ = plant.saturate(rng.uniform(-12, 5, n), rng.uniform(-0.8, 0.8, n), P)
        target = np.vstack([d_t, a_t])
        for k in (1, 5, 10):
            ref = X.copy()
            for _ in range(k):
                ref = integ.step(ref, a_t, d_t, 0.01, target=target)
            got, hits = integ.advance(X, target, 0.01, k)
            assert hits.shape == (k, 0)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
        assert (got[plant.V] >= 0).all() and got[plant.A, 0] >= 0.0   # clamp kept


def test_compiled_kernel_matches_the_numpy_reference_over_a_run() -> None:
    """60 s of commands changing every 0.1 s, as in an experiment, with braking to a stop."""
    _, P, X0 = _random_fleet(7, 9)
    integ = plant.Integrator(P)
    ref, got = X0.copy(), X0.copy()
    stopped = False
    for c in range(600):
        t = c * 0.1
        a_cmd = 2.0 * np.sin(0.3 * t + np.arange(9)) - (12.0 if 20 <= t < 40 else 0.0)
        steer = 0.02 * np.sin(0.5 * t + np.arange(9))
        a_t, d_t, _ = plant.saturate(a_cmd, steer, P)
        target = np.vstack([d_t, a_t])
        for _ in range(10):
            ref = integ.step(ref, a_t, d_t, 0.01, target=target)
        got, _ = integ.advance(got, target, 0.01, 10)
        stopped |= bool((ref[plant.V] == 0).all())
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert stopped                              # every car stopped: the clamp was exercised


def test_compiled_kernel_reports_overlaps_after_every_step() -> None:
    """Two cars closing at 20 m/s touch between two 0.1 s control periods."""
    cars = [CATALOGUE["prius"], CATALOGUE["prius"]]
    P = plant.PlantParams.of(cars)
    X = plant.initial_state(np.array([0.0, 4.3 + 0.5]), np.zeros(2), np.array([30.0, 10.0]),
                            np.zeros(2))
    front = np.array([c.front_m for c in cars])
    rear = np.array([c.rear_overhang_m for c in cars])
    width = np.array([c.width_m for c in cars])
    pairs = (np.array([0]), np.array([1]))
    _, hits = plant.Integrator(P).advance(X, np.zeros((2, 2)), 0.01, 10, pairs,
                                          (front, rear, width))
    gap0 = (X[0, 1] - rear[1]) - (X[0, 0] + front[0])
    assert abs(gap0 - 0.5) < 1e-9                   # 0.5 m apart, closing 0.2 m per step
    assert not hits[:2, 0].any() and hits[2:, 0].all()   # touching from the third step on
