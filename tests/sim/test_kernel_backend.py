"""The simulator's kernels: the ahead-of-time module (built with the package)
and numba's just-in-time compilation of the same source agree bit for bit,
and a stale ahead-of-time module is never used."""

from __future__ import annotations

import numpy as np
import pytest

from picc.sim import _jit, _kernels, kernel


def test_the_backend_is_one_of_the_two_and_names_the_source_it_was_built_from() -> None:
    assert kernel.BACKEND in ("aot", "jit")
    if kernel.BACKEND == "aot":
        assert kernel._mod.__name__ == f"picc.sim._kernels_aot_{_jit.stamp()}"


def test_the_stamp_follows_the_source(tmp_path, monkeypatch) -> None:
    src = tmp_path / "_kernels.py"
    src.write_text("x = 1\n")
    monkeypatch.setattr(_jit, "SOURCE", src)
    a = _jit.aot_name()
    src.write_text("x = 2\n")
    assert _jit.aot_name() != a


def test_every_exported_kernel_has_a_signature_and_a_facade_name() -> None:
    assert set(_jit.SIGNATURES) == {"advance", "scan", "targets", "pid", "cruise", "lane",
                                    "near_pairs", "record", "law_inputs", "command",
                                    "mpc_terms", "longitudinal", "actuate", "mpc_solve",
                                    "sense", "act"}
    for name in _jit.SIGNATURES:
        assert callable(getattr(kernel, name))


@pytest.mark.skipif(kernel.BACKEND != "aot", reason="no ahead-of-time module built")
def test_ahead_of_time_and_just_in_time_kernels_agree_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    n = 37
    for _ in range(20):
        # values across the clamps, with NaN and infinities in the commands
        a = rng.normal(0, 5, n)
        a[rng.integers(0, n, 3)] = np.nan
        steer = rng.normal(0, 0.8, n)
        amax, bmax, smax = rng.uniform(0.5, 4, n), rng.uniform(1, 9, n), rng.uniform(0.1, 0.6, n)
        t_aot, s_aot = kernel.command(a, steer, amax, bmax, smax)
        t_jit, s_jit = _kernels.command(a, steer, amax, bmax, smax)
        assert t_aot.tobytes() == t_jit.tobytes() and (s_aot == s_jit).all()
        idx = rng.permutation(n)[: n // 2].astype(np.int64)
        args = (idx, rng.uniform(-1, 40, n), rng.normal(0, 3, n), rng.normal(0, 3, n),
                rng.normal(0, 0.3, n), rng.normal(0, 0.01, n), rng.uniform(2, 3, n),
                0.5, 1.2, 1.5, 1.0)
        assert kernel.lane(*args).tobytes() == _kernels.lane(*args).tobytes()


def _glue_inputs(rng: np.random.Generator, n: int) -> tuple:
    """Random inputs of the loop's glue kernels: laws and targets of every kind
    (none, g, f, h_y), beacons missing, the laser seeing a target or another car."""
    law = rng.integers(0, 4, n).astype(np.int64)
    tgt = np.where(rng.random(n) < 0.2, -1, rng.integers(0, n, n)).astype(np.int64)
    lat = rng.integers(0, 4, n).astype(np.int64)
    lat_tgt = rng.integers(-1, n, n).astype(np.int64)
    s = rng.uniform(0, 400, n)
    d = rng.uniform(-1, 8, n)
    b_s = np.where(rng.random(n) < 0.1, np.nan, s + rng.normal(0, 1, n))
    hit = np.where(rng.random(n) < 0.5, rng.integers(0, n, n), -1).astype(np.int64)
    cruise_idx = rng.permutation(n)[: n // 2].astype(np.int64)
    pid_idx = rng.permutation(n)[: n // 3].astype(np.int64)
    prof = np.column_stack([rng.uniform(10, 30, len(cruise_idx)), rng.uniform(0, 5, len(cruise_idx)),
                            np.full(len(cruise_idx), 8.0), np.zeros(len(cruise_idx)),
                            np.full(len(cruise_idx), 2.8), np.full(len(cruise_idx), 0.2)])
    return (law, tgt, lat, lat_tgt, 3.0, s, d, rng.normal(0, 0.05, n), rng.normal(0, 0.02, n),
            rng.uniform(0, 30, n), rng.uniform(3, 4, n), rng.uniform(0.8, 1.2, n), b_s,
            rng.uniform(0, 30, n), rng.normal(0, 2, n), rng.uniform(-1, 8, n),
            np.where(rng.random(n) < 0.1, -np.inf, rng.uniform(2, 3, n)), 300.0, hit,
            np.where(hit >= 0, rng.uniform(-2, 60, n), np.nan), 3.5, 3,
            np.where(rng.random(n) < 0.5, -1, rng.integers(0, 3, n)).astype(np.int64),
            rng.uniform(5, 15, n), cruise_idx, rng.integers(0, 3, len(cruise_idx)).astype(np.int64),
            prof, np.array([1.0, 1.5, 0.3, 0.1]), pid_idx, rng.normal(0, 2, len(pid_idx)),
            rng.integers(-1, n, len(pid_idx)).astype(np.int64),
            np.array([0.05, 0.2, 0.01, 0.8, 1.0, 20.0, -3.5, 2.0, 3.0]))


def longitudinal(f, args: tuple) -> list[np.ndarray]:
    """``f`` (kernel.longitudinal or its source) on ``args`` (in
    :func:`_glue_inputs`' order: law_inputs' arguments, then the lane to leave
    for, d_x and the laws' state), its eight outputs written into arrays that
    hold garbage before (every element is written)."""
    n = len(args[5])
    outs = [np.full(n, 7.5) for _ in range(7)] + [np.ones(n, dtype=bool)]
    f(*args[0:4], args[10], args[11], *args[17:32], *outs, *args[4:10], *args[12:17])
    return outs


def actuate(f, args: tuple) -> list[np.ndarray]:
    """``f`` (kernel.actuate or its source) on ``args``, its outputs as for
    :func:`longitudinal`."""
    n = len(args[0])
    outs = [np.full((2, n), 7.5), np.ones(n, dtype=bool), np.full(n, 7.5)]
    f(*args, *outs)
    return outs


@pytest.mark.skipif(kernel.BACKEND != "aot", reason="no ahead-of-time module built")
def test_ahead_of_time_and_just_in_time_loop_glue_agree_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        args = _glue_inputs(rng, 37)
        a_args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
        j_args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)
        out_a = longitudinal(kernel.longitudinal, a_args)
        out_j = longitudinal(_kernels.longitudinal, j_args)
        for x, y in zip(out_a, out_j):
            assert x.tobytes() == y.tobytes()
        # the state the kernel keeps in place: exit lanes, PID integrals, targets
        for p in (22, 29, 30):
            assert a_args[p].tobytes() == j_args[p].tobytes()
        a_cmd, gap, d_ref, head_err = out_a[0], out_a[1], out_a[5], out_a[6]
        n = len(a_cmd)
        act = (a_cmd, args[9], args[6], d_ref, head_err, rng.normal(0, 0.01, n),
               rng.uniform(2, 3, n), rng.uniform(0.5, 4, n), rng.uniform(1, 9, n),
               rng.uniform(0.1, 0.6, n), rng.random(n) < 0.5, args[0], gap, args[23],
               np.array([0.6, 2.5, 1.0, 1.0]))
        for x, y in zip(actuate(kernel.actuate, act), actuate(_kernels.actuate, act)):
            assert x.tobytes() == y.tobytes()


@pytest.mark.skipif(kernel.BACKEND != "aot", reason="no ahead-of-time module built")
def test_ahead_of_time_and_just_in_time_mpc_solvers_agree_bit_for_bit() -> None:
    from picc.sim.cars import CATALOGUE
    from picc.sim.laws.mpc import DV_MAX, E_SCALE, K_E, MAX_ITER, MPC, R_JERK, W_LEVELS
    from picc.sim.plant import PlantParams

    rng = np.random.default_rng(13)
    cars = [CATALOGUE[c] for c in ("prius", "x5", "czero", "x5")]
    P = PlantParams.of(cars)
    law = MPC(np.arange(4), P.accel_lag_s, P.accel_max, P.brake_max)
    for _ in range(20):
        gap = np.where(rng.random(4) < 0.2, np.nan, rng.uniform(0, 40, 4))
        args = (law.idx, gap, np.full(4, 10.0), rng.uniform(15, 30, 4), rng.uniform(15, 30, 4),
                rng.normal(0, 2, 4), rng.normal(0, 1, 4), rng.uniform(-1, 1, 4), law.Phi,
                law.GeT, law.GvT, law.PsiE, law.PsiV, law.l0, law.u0, law.first_jerk, K_E,
                DV_MAX, E_SCALE, W_LEVELS, R_JERK, law.H, law.Hinv)
        xa, wa = law.x.copy(), rng.random(4) < 0.5
        xj, wj = xa.copy(), wa.copy()
        fa, va, fj, vj = np.full(4, 7.5), np.ones(4, bool), np.full(4, -7.5), np.zeros(4, bool)
        failed_a = kernel.mpc_solve(*args, xa, wa, MAX_ITER, fa, va)
        failed_j = _kernels.mpc_solve(*args, xj, wj, MAX_ITER, fj, vj)
        assert fa.tobytes() == fj.tobytes() and (va == vj).all()
        assert failed_a == failed_j and xa.tobytes() == xj.tobytes() and (wa == wj).all()
        law.x = xa


@pytest.mark.skipif(kernel.BACKEND != "aot", reason="no ahead-of-time module built")
def test_ahead_of_time_and_just_in_time_law_period_starts_agree_bit_for_bit() -> None:
    """kernel.sense (plant steps, beacons, laser in one call), cars bunched so
    that pairs touch, from zero steps to a control period's."""
    from picc.sim import plant
    from picc.sim.cars import CATALOGUE

    rng = np.random.default_rng(17)
    n = 12
    cars = [CATALOGUE[c] for c in rng.choice(["prius", "x5", "czero"], n)]
    P = plant.PlantParams.of(cars)
    integ = plant.Integrator(P)
    front = np.array([c.front_m for c in cars])
    rear = np.array([c.rear_overhang_m for c in cars])
    width = np.array([c.width_m for c in cars])
    touches = 0
    for k in (0, 1, 5, 10):
        X = plant.initial_state(np.sort(rng.uniform(0, 60, n)), rng.choice([0.0, 3.5], n),
                                rng.uniform(0, 30, n), rng.normal(0, 0.05, n))
        tgt = np.vstack([rng.normal(0, 0.2, n), rng.uniform(-9, 4, n)])
        pi, pj = np.triu_indices(n, 1)
        leader = rng.random(n) < 0.3
        outs = []
        for f in (kernel.sense, _kernels.sense):
            # X, hits, s, d, b_v, b_a, b_u, b_t, b_leader, laser hit and gap
            bufs = [np.full((6, n), 7.5), np.ones((k, len(pi)), dtype=bool)] + \
                [np.full(n, 7.5) for _ in range(6)] + \
                [np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64), np.full(n, 7.5)]
            touched = f(tgt, integ.inv_wb, integ.inv_lag, integ.rate, 0.01, front, rear, width,
                        tgt[1], leader, 150.0, 4, *bufs[2:], bufs[1], np.full((5, 6, n), 7.5),
                        X, k, pi, pj, bufs[0], 1.25)
            outs.append((touched, bufs))
        (ta, a), (tj, j) = outs
        assert ta == tj and ta == bool(a[1].any())
        touches += ta
        assert (a[8] == leader).all() and (a[2] == a[0][0]).all()
        for x, y in zip(a, j):
            assert x.tobytes() == y.tobytes()
    assert touches                                   # some pair did touch
