"""Gap keeping reaches d_x without oscillating or overshooting into the safety
floor (step tests of the PID and the MPC on the plant), and the lateral law
changes lane smoothly."""

from __future__ import annotations

import numpy as np
import pytest

from picc.sim import plant
from picc.sim.cars import CATALOGUE
from picc.sim.laws.base import LatInputs, LongInputs
from picc.sim.laws.cruise import Profile
from picc.sim.laws.lateral import LaneFollow
from picc.sim.laws.mpc import MPC
from picc.sim.laws.pid import PID

D_X = 10.0
FLOOR = 2.0
DT = 0.01


def _step(law_name: str, car_name: str, e0: float, period: float, T: float = 40.0):
    """Leader at 25 m/s, follower starting ``e0`` metres off d_x; the gap over time."""
    car = CATALOGUE[car_name]
    P = plant.PlantParams.of([car, car])
    integ = plant.Integrator(P)
    X = plant.initial_state(np.array([0.0, -(D_X + e0 + car.length_m)]), np.zeros(2),
                            np.full(2, 25.0), np.zeros(2))
    idx = np.array([1])
    law = PID(idx, period) if law_name == "pid" else MPC(
        idx, np.array([car.accel_lag_s]), np.array([car.accel_max_m_s2]),
        np.array([car.brake_max_m_s2]), dt=period)
    k_law = round(period / DT)
    gaps = []
    a_t = d_t = np.zeros(2)
    for k in range(int(T / DT)):
        gap = (X[0, 0] - car.rear_overhang_m) - (X[0, 1] + car.front_m)
        if k % k_law == 0:
            inp = LongInputs(k * DT, X[plant.V], X[plant.A], np.array([np.nan, gap]),
                             np.array([np.nan, X[plant.V, 0]]), np.array([np.nan, 0.0]),
                             np.full(2, D_X))
            u = law.compute(inp)[0]
            a_t, d_t, _ = plant.saturate(np.array([0.0, u]), np.zeros(2), P)
        X = integ.step(X, a_t, d_t, DT)
        gaps.append(gap)
    return np.array(gaps)


@pytest.mark.parametrize("law, period", [("pid", 0.05), ("mpc", 0.1)])
@pytest.mark.parametrize("car", ["prius", "czero", "x5"])
@pytest.mark.parametrize("e0", [-6.0, 6.0, 15.0])
def test_gap_keeping_step(law: str, period: float, car: str, e0: float) -> None:
    g = _step(law, car, e0, period)
    assert abs(g[-1] - D_X) < 0.1                       # reaches d_x
    assert abs(g[-1000:] - D_X).max() < 0.15            # and stays (last 10 s)
    assert g.min() >= min(g[0], D_X) - 0.5              # no overshoot beyond 0.5 m ...
    assert g.min() > FLOOR                              # ... let alone into the floor
    if e0 < 0:
        assert g.max() <= D_X + 0.5
    # no oscillation: the error changes sign at most once
    e = g[200:] - D_X
    big = e[np.abs(e) > 0.05]
    assert (np.diff(np.sign(big)) != 0).sum() <= 1


def test_cruise_profile_brakes_at_its_rate() -> None:
    p = Profile(27.78, "brake", t0_s=5.0, decel_m_s2=8.0)
    assert p.at(4.0) == (27.78, 0.0)
    v, a = p.at(6.0)
    assert v == pytest.approx(19.78) and a == -8.0
    assert p.at(100.0) == (0.0, 0.0)
    s = Profile(25.0, "sine", t0_s=0.0, amp_m_s=2.0, freq_hz=0.25)
    assert s.at(1.0)[0] == pytest.approx(27.0)


def test_lane_change_is_smooth_and_settles() -> None:
    car = CATALOGUE["prius"]
    P = plant.PlantParams.of([car])
    integ = plant.Integrator(P)
    X = plant.initial_state(np.zeros(1), np.zeros(1), np.full(1, 25.0), np.zeros(1))
    law = LaneFollow(np.array([0]))
    ys = []
    for k in range(int(12 / DT)):
        if k % 5 == 0:
            inp = LatInputs(X[plant.V], X[plant.Y_], X[plant.PSI], np.zeros(1),
                            np.array([3.5]), P.wheelbase_m)
            _, d_t, _ = plant.saturate(np.zeros(1), law.compute(inp), P)
        X = integ.step(X, np.zeros(1), d_t, DT)
        ys.append(X[plant.Y_, 0])
    ys = np.array(ys)
    assert abs(ys[-1] - 3.5) < 0.02
    assert ys.max() < 3.5 + 0.1                         # no overshoot into the next lane
    assert np.diff(ys).max() * 1 / DT <= 1.1            # lateral speed ≤ ~1 m/s


def test_cruise_and_lane_keeping_follow_a_curved_road() -> None:
    """g_x and g_y are 'with respect to the road geometry': on a 300 m-radius
    bend the car keeps its lane centre."""
    from picc.sim.laws.cruise import Cruise
    from picc.sim.road import Road, Section
    road = Road(2, 3.5, (Section(100), Section(400, 1 / 300), Section(200, -1 / 250)))
    car = CATALOGUE["x5"]
    P = plant.PlantParams.of([car])
    integ = plant.Integrator(P)
    x, y, th = road.cartesian(10.0, 3.5)
    X = plant.initial_state(np.array([x]), np.array([y]), np.array([20.0]), np.array([th]))
    lat = LaneFollow(np.array([0]))
    cruise = Cruise(np.array([0]), [Profile(20.0)])
    worst = 0.0
    for k in range(int(30 / DT)):
        if k % 5 == 0:
            s, d, hd, kap = road.frenet(X[plant.X_], X[plant.Y_])
            worst = max(worst, abs(d[0] - 3.5)) if k > 0 else worst
            head = np.mod(X[plant.PSI] - hd + np.pi, 2 * np.pi) - np.pi
            steer = lat.compute(LatInputs(X[plant.V], d, head, kap, np.array([3.5]), P.wheelbase_m))
            nan = np.array([np.nan])
            acc = cruise.compute(LongInputs(k * DT, X[plant.V], X[plant.A], nan, nan, nan, nan))
            a_t, d_t, _ = plant.saturate(acc, steer, P)
        X = integ.step(X, a_t, d_t, DT)
    assert s[0] > 550                                   # through both bends
    assert worst < 0.25                                 # within 25 cm of the lane centre
    assert abs(X[plant.V, 0] - 20.0) < 0.1


def test_the_loops_compiled_glue_computes_what_the_laws_objects_do() -> None:
    """kernel.longitudinal and kernel.actuate (one call per law period in the
    loop) against the laws' own objects composed in numpy: cruise where g_x is
    on or f_x lost its target, the PID (integral reset on a new target) bounded
    by the cruise backstop behind a car that is not its target, the lane an
    h_y vehicle leaves for, both commands clipped -- on random inputs of every
    kind (no law, g, f, h_y; targets missing, unheard, seen by the laser)."""
    from picc.sim import kernel
    from picc.sim.laws.cruise import ACC_LAMBDA, ACC_T_S, Cruise
    from tests.sim.test_kernel_backend import _glue_inputs, actuate, longitudinal

    rng = np.random.default_rng(5)
    for _ in range(30):
        n = 23
        args = list(_glue_inputs(rng, n))
        (lon_law, lon_tgt, lat_law, lat_tgt, t, s, d, psi, th, v, front, rear, b_s, b_v, b_u,
         b_d, b_t, radio, hit, lgap, lane_w, lanes, exit_lane, d_x, c_idx, *_) = args
        cruise = Cruise(c_idx, [Profile(25.0)] * len(c_idx))
        pid = PID(args[28], 0.05)
        pid.integral[:] = args[29]
        prev = args[30].copy()
        args[25:28] = [cruise.kinds, cruise.table, cruise.consts]
        args[29], args[31] = pid.integral.copy(), pid.consts
        exit0 = exit_lane.copy()
        args[22] = exit_lane.copy()
        a_cmd, gap, vt, at, ahead_v, ref, head_err, lost = longitudinal(kernel.longitudinal,
                                                                        tuple(args))
        # the reference: the laws' objects, the rest in numpy
        g, vt2, at2, av2, ref2, he2 = kernel.law_inputs(
            lon_law, lon_tgt, lat_law, lat_tgt, t, s, d, psi, th, v, front, rear, b_s, b_v,
            b_u, b_d, b_t, radio, hit, lgap, lane_w, lanes)
        for mine, theirs in ((gap, g), (vt, vt2), (at, at2), (ahead_v, av2), (head_err, he2)):
            assert mine.tobytes() == theirs.tobytes()
        leaving = lat_law == 3
        own = np.clip(np.rint(d / lane_w), 0, lanes - 1).astype(np.int64)
        beside = np.where(own + 1 < lanes, own + 1, np.maximum(own - 1, 0))
        want_exit = np.where(leaving, np.where(exit0 < 0, beside, exit0), -1)
        assert (args[22] == want_exit).all()
        assert np.array_equal(ref, np.where(leaving, want_exit * lane_w, ref2))
        want_lost = (lon_law == 2) & ~np.isfinite(g) & (lon_tgt >= 0)
        assert (lost == want_lost).all()
        inp = LongInputs(t, v, np.zeros(n), g, vt2, at2, d_x, lgap, av2)
        want = np.zeros(n)
        want[c_idx] = np.where((lon_law[c_idx] == 1) | want_lost[c_idx], cruise.compute(inp),
                               0.0)
        q = pid.idx
        pid.reset(lon_tgt[q] != prev)
        u = pid.compute(inp)
        other = (hit[q] >= 0) & (hit[q] != lon_tgt[q])
        backstop = -((v[q] - av2[q]) + ACC_LAMBDA * (-lgap[q] + ACC_T_S * v[q] + 2.0)) / ACC_T_S
        u = np.where(other & np.isfinite(backstop), np.minimum(u, backstop), u)
        want[q] = np.where((lon_law[q] == 2) & ~want_lost[q], u, want[q])
        assert np.array_equal(a_cmd, want, equal_nan=True)
        assert pid.integral.tobytes() == args[29].tobytes()
        assert (args[30] == lon_tgt[q]).all()
        # actuate: the lateral law over every vehicle and the clipped commands
        P = plant.PlantParams.of([CATALOGUE["prius"]] * n)
        following = rng.random(n) < 0.5
        lat = LaneFollow(np.arange(n, dtype=np.int64))
        target, sat, err = actuate(kernel.actuate, (
            a_cmd, v, d, ref, head_err, np.zeros(n), P.wheelbase_m, P.accel_max, P.brake_max,
            P.steer_max, following, lon_law, gap, d_x, lat.consts))
        steer = lat.compute(LatInputs(v, d, head_err, np.zeros(n), ref, P.wheelbase_m))
        t2, s2 = kernel.command(a_cmd, steer, P.accel_max, P.brake_max, P.steer_max)
        assert target.tobytes() == t2.tobytes() and (sat == s2).all()
        assert np.array_equal(err, np.where(following & (lon_law == 2), gap - d_x, np.nan),
                              equal_nan=True)


def _random_qp(rng: np.random.Generator, n: int = 20):
    """An MPC-shaped QP: H positive definite, bounds on every move and on every
    first difference (the first from a previous move), tight enough to bind."""
    M = rng.normal(0, 1, (n, n))
    H = M @ M.T / n + 0.5 * np.eye(n)
    q = rng.normal(0, 3, n)
    u_prev = rng.uniform(-1, 1)
    jd = rng.uniform(0.3, 1.5)
    lo = np.concatenate([np.full(n, -rng.uniform(1.5, 4)), np.full(n, -jd)])
    hi = np.concatenate([np.full(n, rng.uniform(1.5, 3)), np.full(n, jd)])
    lo[n] += u_prev
    hi[n] += u_prev
    return H, q, lo, hi, u_prev


def _constraint_matrix(n: int) -> np.ndarray:
    return np.vstack([np.eye(n), np.eye(n) - np.eye(n, k=-1)])


def test_the_mpc_qp_solver_finds_the_constrained_optimum() -> None:
    """The compiled active-set solver of the MPC's QP, on random problems of its
    shape from a cold start (the last move held) and from a feasible point
    elsewhere: feasible, the KKT conditions hold (the gradient is a combination
    of the active constraints with multipliers of the right sign), and no
    feasible point nearby is better."""
    from scipy.optimize import lsq_linear

    from picc.sim import _kernels

    rng = np.random.default_rng(3)
    n = 20
    A = _constraint_matrix(n)
    active_seen = 0
    for trial in range(60):
        H, q, lo, hi, u_prev = _random_qp(rng)
        x = np.full(n, u_prev) if trial % 2 else np.clip(
            np.cumsum(rng.uniform(-0.2, 0.2, n)) + u_prev, lo[:n] + 0.5, hi[:n] - 0.5)
        if not ((A @ x >= lo - 1e-12) & (A @ x <= hi + 1e-12)).all():
            x = np.full(n, u_prev)
        assert _kernels._qp(H, np.linalg.inv(H), q, lo, hi, x, 200)
        Ax = A @ x
        assert ((Ax >= lo - 1e-9) & (Ax <= hi + 1e-9)).all()
        at_lo, at_hi = np.abs(Ax - lo) < 1e-8, np.abs(Ax - hi) < 1e-8
        act = at_lo | at_hi
        active_seen += int(act.sum())
        g = H @ x + q
        if act.any():
            # multipliers of the right sign (>= 0 at a lower bound, <= 0 at an
            # upper) that make the gradient; several rows may be active at once
            lb = np.where(at_lo[act], 0.0, -np.inf)
            ub = np.where(at_lo[act], np.inf, 0.0)
            fit = lsq_linear(A[act].T, g, bounds=(lb, ub), tol=1e-12)
            assert np.abs(A[act].T @ fit.x - g).max() < 1e-7
        else:
            assert np.abs(g).max() < 1e-7
        f = 0.5 * x @ H @ x + q @ x
        for _ in range(20):
            y = x + rng.normal(0, 0.05, n)
            Ay = A @ y
            if ((Ay >= lo) & (Ay <= hi)).all():
                assert 0.5 * y @ H @ y + q @ y >= f - 1e-12
    assert active_seen > 60            # the bounds did bind


def test_mpc_holds_the_last_move_of_a_vehicle_without_target_and_solves_the_others() -> None:
    car = CATALOGUE["prius"]
    P = plant.PlantParams.of([car] * 3)
    law = MPC(np.arange(3), P.accel_lag_s, P.accel_max, P.brake_max, dt=0.1)
    gap = np.array([14.0, np.nan, 6.0])         # far, no target, too close
    inp = LongInputs(0.0, np.full(3, 25.0), np.array([0.0, -0.4, 0.0]), gap,
                     np.full(3, 25.0), np.zeros(3), np.full(3, D_X))
    first = law.compute(inp)
    assert first[0] > 0 and first[2] < 0 and first[1] == -0.4
    assert law.failures == 0 and list(law.warm) == [True, False, True]
    # the jerk limit holds from the previous move, and a warm start gives the same
    again = law.compute(inp)
    assert (np.abs(again - first) <= 12.0 * 0.1 + 1e-12).all()
