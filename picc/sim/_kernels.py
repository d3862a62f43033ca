"""Compiled kernels for the per-step work of the loop (numba).

The plant's maths is :mod:`picc.sim.plant`'s; this module is the same
classical RK4 step written as loops over vehicles, compiled once by numba
(``cache=True``: the machine code is kept next to this file's bytecode, so a
later process loads it instead of compiling).  numpy cannot make a step cheap
for a few vehicles — each of its ~60 operations costs a microsecond of
dispatch whatever the array's length — and the loop would otherwise pay that
every 10 ms of simulated time.

:func:`advance` integrates ``k`` plant steps of ``dt`` with the commands held
(the loop holds them over a control period), applying the standstill clamp
after every step exactly as :meth:`plant.Integrator.step` does, and checks the
candidate pairs of cars for overlap after every step (the metrics' collision
test, so that no contact between two control periods is missed).
``tests/sim/test_plant.py`` checks the kernel against the numpy reference.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from picc.sim._jit import kernel

Array = NDArray[np.float64]


@kernel()
def _deriv(X: Array, tgt: Array, inv_wb: Array, inv_lag: Array, rate: Array,
           out: Array) -> None:
    n = X.shape[1]
    for i in range(n):
        v = X[2, i]
        v = max(v, 0.0)                      # a stage may dip below 0 at standstill
        psi = X[3, i]
        out[0, i] = v * math.cos(psi)
        out[1, i] = v * math.sin(psi)
        out[2, i] = X[5, i]
        out[3, i] = (v * inv_wb[i]) * math.tan(X[4, i])
        r = (tgt[0, i] - X[4, i]) * inv_lag[0, i]
        r = min(r, rate[i])
        r = max(r, -rate[i])
        out[4, i] = r
        out[5, i] = (tgt[1, i] - X[5, i]) * inv_lag[1, i]


@kernel()
def _overlap(X: Array, i: int, j: int, front: Array, rear: Array, width: Array,
             C: Array) -> bool:
    """Separating-axis test of the rectangles of cars ``i`` and ``j`` (as
    :func:`picc.sim.metrics.overlap`, on the corners of :func:`metrics.corners`)."""
    for r, q in ((0, i), (1, j)):
        c = math.cos(X[3, q])
        s = math.sin(X[3, q])
        lon = (front[q], front[q], -rear[q], -rear[q])
        hw = width[q] * 0.5
        lat = (hw, -hw, -hw, hw)
        for m in range(4):
            C[r, m, 0] = X[0, q] + lon[m] * c - lat[m] * s
            C[r, m, 1] = X[1, q] + lon[m] * s + lat[m] * c
    for r in range(2):
        for e in (1, 3):
            ax = C[r, e, 0] - C[r, 0, 0]
            ay = C[r, e, 1] - C[r, 0, 1]
            amin = np.inf
            amax = -np.inf
            bmin = np.inf
            bmax = -np.inf
            for m in range(4):
                pa = C[0, m, 0] * ax + C[0, m, 1] * ay
                pb = C[1, m, 0] * ax + C[1, m, 1] * ay
                amin = min(amin, pa)
                amax = max(amax, pa)
                bmin = min(bmin, pb)
                bmax = max(bmax, pb)
            if amax < bmin or bmax < amin:
                return False
    return True


@kernel("b1(f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], f8, i8, i8[:], i8[:], f8[:], f8[:], f8[:], f8[:, :], b1[:, :])")
def advance(X: Array, tgt: Array, inv_wb: Array, inv_lag: Array, rate: Array, dt: float,
            k: int, pi: NDArray[np.int64], pj: NDArray[np.int64], front: Array, rear: Array,
            width: Array, Xc: Array, hits: NDArray[np.bool_]) -> bool:
    """``k`` RK4 steps of ``dt`` from ``X`` (6, N) with ``tgt`` = [δ_cmd, a_cmd] (2, N)
    held, the new state written to ``Xc`` (6, N), and ``hits[s, p]`` (its first
    ``k`` rows and P columns) whether pair ``(pi[p], pj[p])`` overlapped after
    step ``s``; returns whether any did.  The caller passes the arrays to
    write into: a kernel's returned array costs the ahead-of-time module a
    microsecond to box (docs/runtime.md)."""
    W = np.empty((5, X.shape[0], X.shape[1]))
    return _rk4(X, tgt, inv_wb, inv_lag, rate, dt, k, pi, pj, front, rear, width, Xc, hits, W)


@kernel()
def _rk4(X: Array, tgt: Array, inv_wb: Array, inv_lag: Array, rate: Array, dt: float,
         k: int, pi: NDArray[np.int64], pj: NDArray[np.int64], front: Array, rear: Array,
         width: Array, Xc: Array, hits: NDArray[np.bool_], W: Array) -> bool:
    """:func:`advance` with its stages' arrays in ``W`` (5, 6, N), which the
    loop allocates once: a fleet's five fresh (6, N) arrays per call were,
    from a few thousand vehicles on, large enough for the C library to map
    and unmap them each time, and the pages' faults cost more than the
    arithmetic."""
    n = X.shape[1]
    Xc[:, :] = X
    k1 = W[0]
    k2 = W[1]
    k3 = W[2]
    k4 = W[3]
    St = W[4]
    C = np.empty((2, 4, 2))
    anyhit = False
    h = 0.5 * dt
    w = dt / 6.0
    for step in range(k):
        _deriv(Xc, tgt, inv_wb, inv_lag, rate, k1)
        for r in range(6):
            for i in range(n):
                St[r, i] = Xc[r, i] + h * k1[r, i]
        _deriv(St, tgt, inv_wb, inv_lag, rate, k2)
        for r in range(6):
            for i in range(n):
                St[r, i] = Xc[r, i] + h * k2[r, i]
        _deriv(St, tgt, inv_wb, inv_lag, rate, k3)
        for r in range(6):
            for i in range(n):
                St[r, i] = Xc[r, i] + dt * k3[r, i]
        _deriv(St, tgt, inv_wb, inv_lag, rate, k4)
        for r in range(6):
            for i in range(n):
                Xc[r, i] = Xc[r, i] + ((((k2[r, i] + k3[r, i]) * 2.0) + k1[r, i]) + k4[r, i]) * w
        # no reversing: at standstill the speed is 0 and braking holds no acceleration
        for i in range(n):
            if not Xc[2, i] > 0.0:
                Xc[2, i] = max(Xc[2, i], 0.0)
                Xc[5, i] = max(Xc[5, i], 0.0)
        for p in range(len(pi)):
            hit = _overlap(Xc, pi[p], pj[p], front, rear, width, C)
            hits[step, p] = hit
            anyhit = anyhit or hit
    return anyhit


# ---------------------------------------------------------------- sensors
@kernel("void(f8[:], f8[:], f8[:], f8[:], f8[:], f8, i8, i8[:], f8[:])")
def scan(s: Array, d: Array, front: Array, rear: Array, width: Array, laser_range: float,
         candidates: int, hit: NDArray[np.int64], gap: Array) -> None:
    """The forward range sensor of every vehicle (:meth:`Sensing.scan`): the first
    of the next ``candidates`` vehicles in road order that overlaps laterally
    and is within range; written to ``hit`` (its index or −1) and ``gap`` ([m]
    or NaN)."""
    n = len(s)
    order = np.argsort(s, kind="mergesort")
    hit[:] = -1
    gap[:] = np.nan
    for q in range(n):
        i = order[q]
        for k in range(1, candidates + 1):
            if q + k >= n:
                break
            j = order[q + k]
            g = (s[j] - rear[j]) - (s[i] + front[i])
            if abs(d[j] - d[i]) < 0.5 * (width[i] + width[j]) and g <= laser_range:
                hit[i] = j
                gap[i] = g
                break


@kernel("UniTuple(f8[:], 4)(i8[:], i8[:], f8, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, i8[:], f8[:], f8[:], f8[:])")
def targets(i_all: NDArray[np.int64], tgt: NDArray[np.int64], t: float, s: Array, front: Array,
            rear: Array, b_s: Array, b_v: Array, b_u: Array, b_d: Array, b_t: Array,
            radio: float, laser_hit: NDArray[np.int64], laser_gap: Array, v: Array, d: Array,
            ) -> tuple[Array, Array, Array, Array]:
    """Vectorised :meth:`Sensing.target_state` (see :func:`picc.sim.sensors.targets`).

    A vehicle the laser sees but has not heard yet (its first beacons lost) is
    measured by the sensor itself: speed ``v`` and lateral position ``d``, as
    the reference does -- never the empty (NaN) beacon slot, which would turn
    into a NaN command and a NaN plant state."""
    m = len(tgt)
    gap = np.empty(m)
    vt = np.empty(m)
    at = np.empty(m)
    dt_ = np.empty(m)
    for q in range(m):
        g, v_t, a_t, d_t = _target(i_all[q], tgt[q], t, s, front, rear, b_s, b_v, b_u, b_d, b_t,
                                   radio, laser_hit, laser_gap, v, d)
        gap[q] = g
        vt[q] = v_t
        at[q] = a_t
        dt_[q] = d_t
    return gap, vt, at, dt_


@kernel()
def _target(i: int, j: int, t: float, s: Array, front: Array, rear: Array, b_s: Array,
            b_v: Array, b_u: Array, b_d: Array, b_t: Array, radio: float,
            laser_hit: NDArray[np.int64], laser_gap: Array, v: Array, d: Array,
            ) -> tuple[float, float, float, float]:
    """:func:`targets` of vehicle ``i`` towards ``j`` (none if negative): gap,
    speed, acceleration and lateral position, NaN where not known."""
    gap = vt = at = dt_ = np.nan
    if j < 0:
        return gap, vt, at, dt_
    laser = laser_hit[i] == j
    heard = j != i and np.isfinite(b_t[j]) and abs(b_s[j] - s[i]) <= radio
    if laser:
        gap = laser_gap[i]
    elif heard:
        s_j = b_s[j] + b_v[j] * (t - b_t[j])
        gap = (s_j - rear[j]) - (s[i] + front[i])
    if laser or heard:
        vt = b_v[j] if np.isfinite(b_v[j]) else v[j]
        at = b_u[j]
        dt_ = b_d[j] if np.isfinite(b_d[j]) else d[j]
    return gap, vt, at, dt_


# ------------------------------------------------------------------- laws
@kernel("f8[:](i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8, f8, f8, f8, f8, f8)")
def pid(idx: NDArray[np.int64], gap: Array, d_x: Array, vt: Array, v: Array, at: Array,
        integral: Array, dt: float, kp: float, ki: float, kd: float, i_band: float,
        i_max: float, lo_c: float, hi_c: float, ttc_e: float) -> Array:
    """:class:`picc.sim.laws.pid.PID`'s law; updates ``integral`` in place."""
    m = len(idx)
    u = np.zeros(m)
    for q in range(m):
        i = idx[q]
        e = gap[i] - d_x[i]
        valid = np.isfinite(e)
        de = vt[i] - v[i]
        if not valid:
            e = 0.0
            de = 0.0
        if abs(e) < i_band:
            integral[q] = min(max(integral[q] + e * dt, -i_max), i_max)
        if not valid:
            continue
        ff = at[i] if np.isfinite(at[i]) else 0.0
        fb = kp * e + ki * integral[q] + kd * de
        ttc = gap[i] / max(-de, 1e-6) if de < 0 else np.inf
        lo = -np.inf if (ttc < ttc_e or gap[i] < 0.5 * d_x[i]) else lo_c
        u[q] = ff + min(max(fb, lo), hi_c)
    return u


@kernel("f8[:](i8[:], f8, f8[:], f8[:], f8[:], i8[:], f8[:, :], f8, f8, f8, f8)")
def cruise(idx: NDArray[np.int64], t: float, v: Array, ahead_gap: Array, ahead_v: Array,
           kind: NDArray[np.int64], prof: Array, kp: float, clamp: float, acc_t: float,
           acc_lambda: float) -> Array:
    """:class:`picc.sim.laws.cruise.Cruise`'s law; ``prof`` rows per vehicle:
    speed, t0, decel, to, amp, freq (``kind`` 0 constant, 1 brake, 2 sine)."""
    m = len(idx)
    u = np.empty(m)
    for q in range(m):
        i = idx[q]
        vr = prof[q, 0]
        ar = 0.0
        t0 = prof[q, 1]
        if kind[q] == 1 and t >= t0:
            vb = prof[q, 0] - prof[q, 2] * (t - t0)
            if vb > prof[q, 3]:
                vr, ar = vb, -prof[q, 2]
            else:
                vr, ar = prof[q, 3], 0.0
        elif kind[q] == 2 and t >= t0:
            w = 2 * np.pi * prof[q, 5]
            ph = w * (t - t0)
            vr = prof[q, 0] + prof[q, 4] * math.sin(ph)
            ar = prof[q, 4] * w * math.cos(ph)
        if ar != 0.0:
            uq = ar
        else:
            uq = min(max(kp * (vr - v[i]), -clamp), clamp)
        g = ahead_gap[i]
        if np.isfinite(g):
            acc = -((v[i] - ahead_v[i]) + acc_lambda * (-g + acc_t * v[i] + 2.0)) / acc_t
            uq = min(uq, acc)
        u[q] = uq
    return u


@kernel("f8[:](i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8, f8, f8)")
def lane(idx: NDArray[np.int64], v: Array, d: Array, d_ref: Array, heading_err: Array,
         curv: Array, wheelbase: Array, kd: float, kpsi: float, v_lat_max: float,
         v_min: float) -> Array:
    """:class:`picc.sim.laws.lateral.LaneFollow`'s law."""
    m = len(idx)
    out = np.empty(m)
    for q in range(m):
        out[q] = _lane(idx[q], v, d, d_ref, heading_err, curv, wheelbase, kd, kpsi, v_lat_max,
                       v_min)
    return out


@kernel()
def _lane(i: int, v: Array, d: Array, d_ref: Array, heading_err: Array, curv: Array,
          wheelbase: Array, kd: float, kpsi: float, v_lat_max: float, v_min: float) -> float:
    """:func:`lane`'s steering command of vehicle ``i``."""
    vv = max(v[i], v_min)
    d_dot = min(max(-kd * (d[i] - d_ref[i]), -v_lat_max), v_lat_max)
    psi_des = math.asin(min(max(d_dot / vv, -0.5), 0.5))
    r = vv * curv[i] + kpsi * (psi_des - heading_err[i])
    return math.atan(wheelbase[i] * r / vv)


# ---------------------------------------------------------------- metrics
@kernel("i8(f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, i8[:], i8[:])")
def near_pairs(s: Array, d: Array, v: Array, front: Array, rear: Array, width: Array,
               a_max: Array, T: float, pi: NDArray[np.int64], pj: NDArray[np.int64]) -> int:
    """:meth:`picc.sim.metrics.Metrics.near_pairs`: for each car, every car ahead of
    it in road order until none further can be near (the reference points are
    sorted, so the scan stops once s_j − s_i exceeds the largest reach).  The
    pairs are written to ``pi``, ``pj`` as far as they hold; returns how many
    there are (more than ``len(pi)``: call again with larger arrays)."""
    n = len(s)
    if n < 2:
        return 0
    order = np.argsort(s, kind="mergesort")
    cap = len(pi)
    m = 0
    rear_max = rear.max()
    a_top = a_max.max()
    v_spread = v.max() - v.min()
    for q in range(n - 1):
        i = order[q]
        reach = front[i] + rear_max + 1.0 + v_spread * T + 0.5 * (a_max[i] + a_top) * T * T
        for r in range(q + 1, n):
            j = order[r]
            if s[j] - s[i] > reach:
                break
            a2 = a_max[i] + a_max[j]
            lon = abs(v[j] - v[i]) * T + 0.5 * a2 * T * T
            lat = (abs(v[i]) + abs(v[j]) + a2 * T) * T
            if (s[j] - rear[j]) - (s[i] + front[i]) < 1.0 + lon and \
                    abs(d[j] - d[i]) < 0.5 * (width[i] + width[j]) + 0.5 + lat:
                if m < cap:
                    pi[m] = i
                    pj[m] = j
                m += 1
    return m


@kernel("Tuple((f8, i8, f8, f8, b1))(f8, f8[:], f8[:], f8[:], i8[:], b1[:], f8[:], f8, b1, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:])")
def record(dt: float, v: Array, a: Array, laser_gap: Array, laser_hit: NDArray[np.int64],
           saturated: NDArray[np.bool_], follow_err: Array, floor: float, first: bool,
           veh_min_gap: Array, peak_accel: Array, peak_brake: Array, peak_jerk: Array,
           sat_time: Array, err_max: Array, err_sq: Array, err_n: Array, a_prev: Array,
           v_prev: Array) -> tuple[float, int, float, float, bool]:
    """The per-period part of :meth:`picc.sim.metrics.Metrics.record`, in place;
    returns (least gap now, its vehicle or −1, least headway, least TTC, any gap
    under the floor)."""
    n = len(v)
    g_min = np.inf
    g_at = -1
    hw = np.inf
    ttc = np.inf
    below = False
    for i in range(n):
        j = laser_hit[i]
        if j >= 0:
            g = laser_gap[i]
            if g < g_min:
                g_min = g
                g_at = i
            veh_min_gap[i] = min(veh_min_gap[i], g)
            if v[i] > 0.5:
                hw = min(hw, g / v[i])
            closing = v[i] - v[j]
            if closing > 1e-3:
                ttc = min(ttc, max(g, 0.0) / closing)
            if g < floor:
                below = True
        peak_accel[i] = max(peak_accel[i], a[i])
        peak_brake[i] = max(peak_brake[i], -a[i])
        if not first and v[i] > 0.5 and v_prev[i] > 0.5:
            peak_jerk[i] = max(peak_jerk[i], abs(a[i] - a_prev[i]) / dt)
        a_prev[i] = a[i]
        v_prev[i] = v[i]
        if saturated[i]:
            sat_time[i] += dt
        e = follow_err[i]
        if np.isfinite(e):
            e = abs(e)
            err_max[i] = max(err_max[i], e)
            err_sq[i] += e * e
            err_n[i] += 1
    return g_min, g_at, hw, ttc, below


# ------------------------------------------------------------ loop glue
@kernel("b1(f8[:, :], f8[:], f8[:, :], f8[:], f8, f8[:], f8[:], f8[:], f8[:], b1[:], f8, i8, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1[:], i8[:], f8[:], b1[:, :], f8[:, :, :], f8[:, :], i8, i8[:], i8[:], f8[:, :], f8)")
def sense(tgt: Array, inv_wb: Array, inv_lag: Array, rate: Array, dt: float, front: Array,
          rear: Array, width: Array, u: Array, leader: NDArray[np.bool_], laser_range: float,
          candidates: int, s: Array, d: Array, b_v: Array, b_a: Array, b_u: Array,
          b_t: Array, b_leader: NDArray[np.bool_], laser_hit: NDArray[np.int64],
          laser_gap: Array, hits: NDArray[np.bool_], W: Array, X: Array, k: int,
          pi: NDArray[np.int64], pj: NDArray[np.int64], Xc: Array, t: float) -> bool:
    """A law period's start on a straight road when every vehicle beacons and
    none is lost, in one call (the loop's fast path, see :mod:`picc.sim.loop`):
    :func:`advance` of ``k`` plant steps into ``Xc`` and ``hits`` (returns
    whether any pair touched; its stages' arrays in ``W``, as :func:`_rk4`); the Frenet position (``s`` = x, ``d`` = y);
    every vehicle's beacon (speed, acceleration, the controller's
    acceleration ``u``, the time ``t``, the ``leader`` flag; its position is
    ``s``, ``d``); :func:`scan` into ``laser_hit``, ``laser_gap``.  The
    arguments that are the same arrays every period come first (the loop
    binds them once)."""
    anyhit = _rk4(X, tgt, inv_wb, inv_lag, rate, dt, k, pi, pj, front, rear, width, Xc, hits,
                  W)
    n = X.shape[1]
    for i in range(n):
        s[i] = Xc[0, i]
        d[i] = Xc[1, i]
        b_v[i] = Xc[2, i]
        b_a[i] = Xc[5, i]
        b_u[i] = u[i]
        b_t[i] = t
        b_leader[i] = leader[i]
    scan(s, d, front, rear, width, laser_range, candidates, laser_hit, laser_gap)
    return anyhit


@kernel("UniTuple(f8[:], 6)(i8[:], i8[:], i8[:], i8[:], f8, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, i8[:], f8[:], f8, i8)")
def law_inputs(lon_law: NDArray[np.int64], lon_tgt: NDArray[np.int64],
               lat_law: NDArray[np.int64], lat_tgt: NDArray[np.int64], t: float, s: Array,
               d: Array, psi: Array, road_heading: Array, v: Array, front: Array, rear: Array,
               b_s: Array, b_v: Array, b_u: Array, b_d: Array, b_t: Array, radio: float,
               laser_hit: NDArray[np.int64], laser_gap: Array, lane_w: float, lanes: int,
               ) -> tuple[Array, Array, Array, Array, Array, Array]:
    """What the laws read, for every vehicle: the gap keeper's target (gap, speed,
    acceleration: :func:`targets` towards the f_x target), the speed of the
    vehicle the laser sees, and for the lateral law the lane centre to keep or
    reach (f_y: the target's lane, else the own) and the heading error to the
    road, wrapped to [−π, π).  Returns (gap, v_t, a_t, ahead_v, d_ref, head_err)."""
    n = len(s)
    gap = np.empty(n)
    vt = np.empty(n)
    at = np.empty(n)
    ahead_v = np.empty(n)
    d_ref = np.empty(n)
    head_err = np.empty(n)
    _law_inputs(lon_law, lon_tgt, lat_law, lat_tgt, t, s, d, psi, road_heading, v, front, rear,
                b_s, b_v, b_u, b_d, b_t, radio, laser_hit, laser_gap, lane_w, lanes, gap, vt,
                at, ahead_v, d_ref, head_err)
    return gap, vt, at, ahead_v, d_ref, head_err


@kernel()
def _law_inputs(lon_law: NDArray[np.int64], lon_tgt: NDArray[np.int64],
                lat_law: NDArray[np.int64], lat_tgt: NDArray[np.int64], t: float, s: Array,
                d: Array, psi: Array, road_heading: Array, v: Array, front: Array, rear: Array,
                b_s: Array, b_v: Array, b_u: Array, b_d: Array, b_t: Array, radio: float,
                laser_hit: NDArray[np.int64], laser_gap: Array, lane_w: float, lanes: int,
                gap: Array, vt: Array, at: Array, ahead_v: Array, d_ref: Array,
                head_err: Array) -> None:
    """:func:`law_inputs` written into the last six arguments, vehicle by vehicle
    (no array of a fleet's length made per call)."""
    for i in range(len(s)):
        g, v_t, a_t, _ = _target(i, lon_tgt[i] if lon_law[i] == 2 else -1, t, s, front, rear,
                                 b_s, b_v, b_u, b_d, b_t, radio, laser_hit, laser_gap, v, d)
        gap[i] = g
        vt[i] = v_t
        at[i] = a_t
        d_t = _target(i, lat_tgt[i] if lat_law[i] == 2 else -1, t, s, front, rear, b_s, b_v,
                      b_u, b_d, b_t, radio, laser_hit, laser_gap, v, d)[3]
        ahead_v[i] = v[laser_hit[i]] if laser_hit[i] >= 0 else np.nan
        dd = d_t if np.isfinite(d_t) else d[i]
        lane = min(max(np.rint(dd / lane_w), 0.0), lanes - 1.0)
        d_ref[i] = lane * lane_w
        head_err[i] = ((psi[i] - road_heading[i] + np.pi) % (2 * np.pi)) - np.pi


@kernel("Tuple((f8[:, :], b1[:]))(f8[:], f8[:], f8[:], f8[:], f8[:])")
def command(a_cmd: Array, steer: Array, accel_max: Array, brake_max: Array,
            steer_max: Array) -> tuple[Array, NDArray[np.bool_]]:
    """:func:`picc.sim.plant.saturate` stacked as the plant's held target
    [δ_cmd, a_cmd] (2, N), and which vehicles hit a longitudinal limit."""
    n = len(a_cmd)
    tgt = np.empty((2, n))
    sat = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        _command(i, a_cmd, steer[i], accel_max, brake_max, steer_max, tgt, sat)
    return tgt, sat


@kernel()
def _command(i: int, a_cmd: Array, steer: float, accel_max: Array, brake_max: Array,
             steer_max: Array, tgt: Array, sat: NDArray[np.bool_]) -> None:
    """:func:`command` of vehicle ``i`` (its steering command ``steer``), written
    to ``tgt[:, i]`` and ``sat[i]``."""
    a = min(max(a_cmd[i], -brake_max[i]), accel_max[i])
    sat[i] = a != a_cmd[i]
    tgt[1, i] = a
    tgt[0, i] = min(max(steer, -steer_max[i]), steer_max[i])


@kernel("void(i8[:], i8[:], i8[:], i8[:], f8[:], f8[:], f8, i8[:], f8[:], f8, i8, i8[:], f8[:], i8[:], i8[:], f8[:, :], f8[:], i8[:], f8[:], i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1[:], f8, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:])")
def longitudinal(lon_law: NDArray[np.int64], lon_tgt: NDArray[np.int64],
                 lat_law: NDArray[np.int64], lat_tgt: NDArray[np.int64], front: Array,
                 rear: Array, radio: float, laser_hit: NDArray[np.int64], laser_gap: Array,
                 lane_w: float, lanes: int, exit_lane: NDArray[np.int64], d_x: Array,
                 cruise_idx: NDArray[np.int64], cruise_kind: NDArray[np.int64],
                 cruise_prof: Array, cruise_c: Array, pid_idx: NDArray[np.int64],
                 pid_integral: Array, pid_prev_tgt: NDArray[np.int64], pid_c: Array,
                 a_cmd: Array, gap: Array, vt: Array, at: Array, ahead_v: Array, ref: Array,
                 head_err: Array, lost: NDArray[np.bool_], t: float, s: Array, d: Array,
                 psi: Array, road_heading: Array, v: Array, b_s: Array, b_v: Array,
                 b_u: Array, b_d: Array, b_t: Array) -> None:
    """One law period's inputs and longitudinal commands but MPC's, in one call
    (the loop's glue, see :mod:`picc.sim.loop`): :func:`law_inputs`; the lane
    an h_y vehicle leaves for (``exit_lane``, in place: the lane beside its own
    when the law began, −1 off h_y) as its lateral reference; the cruise law
    (:func:`cruise`, ``cruise_c`` = k_p, clamp, T, λ) where g_x is on or f_x
    has lost its target; the PID (:func:`pid`, ``pid_c`` = dt, k_p, k_i, k_d,
    band, i_max, comfort low, high, TTC) with its integral reset where the
    target changed (``pid_prev_tgt``, in place) and bounded by the cruise law's
    backstop behind a car ahead that is not its target.  Writes (a_cmd, gap,
    v_t, a_t, ahead_v, d_ref, head_err, lost), the eight arguments after
    ``pid_c``.  The arguments that are the same arrays every period come
    first (the loop binds them once), the time and what the plant and the
    beacons give after ``lost``."""
    n = len(s)
    _law_inputs(lon_law, lon_tgt, lat_law, lat_tgt, t, s, d, psi, road_heading, v, front, rear,
                b_s, b_v, b_u, b_d, b_t, radio, laser_hit, laser_gap, lane_w, lanes, gap, vt, at,
                ahead_v, ref, head_err)
    lost[:] = False
    for i in range(n):
        if lat_law[i] == 3:
            if exit_lane[i] < 0:
                own = int(min(max(np.rint(d[i] / lane_w), 0.0), lanes - 1.0))
                exit_lane[i] = own + 1 if own + 1 < lanes else max(own - 1, 0)
            ref[i] = exit_lane[i] * lane_w
        else:
            exit_lane[i] = -1
        lost[i] = lon_law[i] == 2 and not np.isfinite(gap[i]) and lon_tgt[i] >= 0
    a_cmd[:] = 0.0
    if len(cruise_idx):
        cu = cruise(cruise_idx, t, v, laser_gap, ahead_v, cruise_kind, cruise_prof,
                    cruise_c[0], cruise_c[1], cruise_c[2], cruise_c[3])
        for q in range(len(cruise_idx)):
            i = cruise_idx[q]
            a_cmd[i] = cu[q] if (lon_law[i] == 1 or lost[i]) else 0.0
    if len(pid_idx):
        for q in range(len(pid_idx)):
            tg = lon_tgt[pid_idx[q]]
            if tg != pid_prev_tgt[q]:
                pid_integral[q] = 0.0
            pid_prev_tgt[q] = tg
        u = pid(pid_idx, gap, d_x, vt, v, at, pid_integral, pid_c[0], pid_c[1], pid_c[2],
                pid_c[3], pid_c[4], pid_c[5], pid_c[6], pid_c[7], pid_c[8])
        acc_t, acc_lambda = cruise_c[2], cruise_c[3]
        for q in range(len(pid_idx)):
            i = pid_idx[q]
            h = laser_hit[i]
            if h >= 0 and h != lon_tgt[i]:
                b = -((v[i] - ahead_v[i]) + acc_lambda * (-laser_gap[i] + acc_t * v[i] + 2.0)) \
                    / acc_t
                if np.isfinite(b) and b < u[q]:
                    u[q] = b                 # as np.minimum: a NaN command stays NaN
            if lon_law[i] == 2 and not lost[i]:
                a_cmd[i] = u[q]


@kernel("void(f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1[:], i8[:], f8[:], f8[:], f8[:], f8[:, :], b1[:], f8[:])")
def actuate(a_cmd: Array, v: Array, d: Array, d_ref: Array, heading_err: Array, curv: Array,
            wheelbase: Array, accel_max: Array, brake_max: Array, steer_max: Array,
            following: NDArray[np.bool_], lon_law: NDArray[np.int64], gap: Array,
            d_x: Array, lane_c: Array, tgt: Array, sat: NDArray[np.bool_], err: Array) -> None:
    """Every vehicle's lateral law (:func:`lane`, ``lane_c`` = k_d, k_ψ, v_lat,max,
    v_min), both commands clipped (:func:`command`), and the spacing error of
    the vehicles following on f_x (NaN for the others), written to (target,
    saturated, follow_err), the last three arguments."""
    n = len(a_cmd)
    for i in range(n):
        steer = _lane(i, v, d, d_ref, heading_err, curv, wheelbase, lane_c[0], lane_c[1],
                      lane_c[2], lane_c[3])
        _command(i, a_cmd, steer, accel_max, brake_max, steer_max, tgt, sat)
        err[i] = gap[i] - d_x[i] if following[i] and lon_law[i] == 2 else np.nan


@kernel("i8(f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1[:], i8[:], f8[:], f8[:], f8[:], f8[:, :], b1[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8[:], i8[:], f8, f8, f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], i8[:], i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1)")
def act(a_cmd: Array, d_ref: Array, heading_err: Array, wheelbase: Array, accel_max: Array,
        brake_max: Array, steer_max: Array, following: NDArray[np.bool_],
        lon_law: NDArray[np.int64], gap: Array, d_x: Array, lane_c: Array, tgt: Array,
        sat: NDArray[np.bool_], err: Array, front: Array, rear: Array, width: Array,
        a_max: Array, horizon: float, laser_gap: Array, laser_hit: NDArray[np.int64],
        dt: float, floor: float, veh_min_gap: Array, peak_accel: Array, peak_brake: Array,
        peak_jerk: Array, sat_time: Array, err_max: Array, err_sq: Array, err_n: Array,
        a_prev: Array, v_prev: Array, res: Array, pi: NDArray[np.int64],
        pj: NDArray[np.int64], v: Array, d: Array, curv: Array, s: Array, a: Array,
        first: bool) -> int:
    """A law period's end in one call (the loop's glue, see :mod:`picc.sim.loop`):
    :func:`actuate` into ``tgt``, ``sat``, ``err``; :func:`near_pairs` of the
    cars at ``s``, ``d`` within ``horizon`` into ``pi``, ``pj`` (returns how many
    pairs there are, as it does); :func:`record` of the metrics, its five
    results in ``res`` (least gap, its vehicle, least headway, least TTC, 1.0
    if a gap is under the floor else 0.0).  The arguments that are the same
    arrays every period come first (the loop binds them once)."""
    actuate(a_cmd, v, d, d_ref, heading_err, curv, wheelbase, accel_max, brake_max, steer_max,
            following, lon_law, gap, d_x, lane_c, tgt, sat, err)
    m = near_pairs(s, d, v, front, rear, width, a_max, horizon, pi, pj)
    g_min, g_at, hw, ttc, below = record(dt, v, a, laser_gap, laser_hit, sat, err, floor, first,
                                         veh_min_gap, peak_accel, peak_brake, peak_jerk,
                                         sat_time, err_max, err_sq, err_n, a_prev, v_prev)
    res[0] = g_min
    res[1] = g_at
    res[2] = hw
    res[3] = ttc
    res[4] = 1.0 if below else 0.0
    return m


# -------------------------------------------------------------------- MPC
@kernel("Tuple((f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], b1[:]))(i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:], i8[:], f8, f8, f8, i8, f8)")
def mpc_terms(idx: NDArray[np.int64], gap: Array, d_x: Array, vt: Array, v: Array, at: Array,
              a: Array, u_prev: Array, Phi: Array, GeT: Array, GvT: Array, PsiE: Array,
              PsiV: Array, l0: Array, u0: Array, first_jerk: NDArray[np.int64], k_e: float,
              dv_max: float, e_scale: float, w_levels: int, r_jerk: float,
              ) -> tuple[Array, Array, Array, Array, Array, Array, NDArray[np.bool_]]:
    """The QP's varying terms for :class:`picc.sim.laws.mpc.MPC` (same maths as
    its docstring): (q (m·n), q_e, q_v, r, l, u, valid)."""
    m = len(idx)
    n = PsiE.shape[1]
    q = np.empty(m * n)
    qe = np.empty(m)
    qv = np.empty(m)
    r = np.empty(m)
    valid = np.empty(m, dtype=np.bool_)
    ce = np.empty(n)
    cv = np.empty(n)
    for j in range(m):
        i = idx[j]
        e0 = gap[i] - d_x[i]
        ok = np.isfinite(e0)
        valid[j] = ok
        if not ok:
            e0 = 0.0
        dv0 = vt[i] - v[i] if ok else 0.0
        aL = at[i] if ok and np.isfinite(at[i]) else 0.0
        w = np.rint(min(abs(e0) / e_scale, 1.0) * w_levels) / w_levels
        qe[j] = 1.0 - 0.7 * w if ok else 0.0
        qv[j] = 1.0 + 4.0 * w if ok else 0.0
        r[j] = 0.5 + (1.0 - w)
        dv_ref = -min(max(k_e * e0, -dv_max), dv_max)
        z = (e0, dv0, a[i])
        for k in range(n):
            c_e = Phi[j, 3 * k, 0] * z[0] + Phi[j, 3 * k, 1] * z[1] + Phi[j, 3 * k, 2] * z[2]
            c_v = (Phi[j, 3 * k + 1, 0] * z[0] + Phi[j, 3 * k + 1, 1] * z[1]
                   + Phi[j, 3 * k + 1, 2] * z[2])
            ce[k] = c_e + PsiE[j, k] * aL
            cv[k] = c_v + PsiV[j, k] * aL - dv_ref
        for k in range(n):
            se = 0.0
            sv = 0.0
            for h in range(n):
                se += GeT[j, k, h] * ce[h]
                sv += GvT[j, k, h] * cv[h]
            q[j * n + k] = qe[j] * se + qv[j] * sv - r[j] * aL
        q[j * n] -= r_jerk * u_prev[j]
    lo = l0.copy()
    hi = u0.copy()
    for j in range(m):
        lo[first_jerk[j]] += u_prev[j]
        hi[first_jerk[j]] += u_prev[j]
    return q, qe, qv, r, lo, hi, valid


@kernel()
def _row_dot(r: int, n: int, y: Array) -> float:
    """Row ``r`` of the MPC's constraint matrix [I; D] times ``y`` (D: first
    differences, its first row u_0 itself)."""
    if r < n:
        return y[r]
    k = r - n
    return y[k] - y[k - 1] if k >= 1 else y[k]


@kernel()
def _qp(H: Array, Hi: Array, q: Array, lo: Array, hi: Array, x: Array, max_iter: int) -> bool:
    """Minimise ½ xᵀHx + qᵀx subject to lo ≤ [I; D] x ≤ hi by a primal active-set
    method (Nocedal & Wright, Algorithm 16.3) from the feasible ``x`` (in place),
    each step solved in the range space with ``Hi`` = H⁻¹; False when it has
    not converged within ``max_iter`` steps."""
    n = len(x)
    rows = 2 * n
    in_w = np.zeros(rows, dtype=np.bool_)
    w_row = np.empty(rows, dtype=np.int64)
    w_up = np.zeros(rows, dtype=np.bool_)          # the upper bound is the active one
    nw = 0
    g = np.empty(n)
    p = np.empty(n)
    B = np.empty((rows, n))                        # rows of A_W H⁻¹
    S = np.empty((rows, rows))
    mu = np.empty(rows)
    for _ in range(max_iter):
        for a in range(n):
            acc = q[a]
            for b in range(n):
                acc += H[a, b] * x[b]
            g[a] = acc
        for a in range(n):
            acc = 0.0
            for b in range(n):
                acc += Hi[a, b] * g[b]
            p[a] = -acc
        if nw:
            for a in range(nw):
                r = w_row[a]
                if r < n:
                    for b in range(n):
                        B[a, b] = Hi[r, b]
                else:
                    k = r - n
                    for b in range(n):
                        B[a, b] = Hi[k, b] - Hi[k - 1, b] if k >= 1 else Hi[k, b]
            for a in range(nw):
                mu[a] = -_row_dot(w_row[a], n, p)  # A_W H⁻¹ g
                for b in range(nw):
                    S[a, b] = _row_dot(w_row[b], n, B[a])
            # S μ = A_W H⁻¹ g: S is symmetric positive definite (Cholesky in place)
            for a in range(nw):
                for b in range(a + 1):
                    acc = S[a, b]
                    for c in range(b):
                        acc -= S[a, c] * S[b, c]
                    if a == b:
                        if acc <= 1e-14:
                            return False           # the working set lost its rank
                        S[a, a] = math.sqrt(acc)
                    else:
                        S[a, b] = acc / S[b, b]
            for a in range(nw):
                acc = mu[a]
                for c in range(a):
                    acc -= S[a, c] * mu[c]
                mu[a] = acc / S[a, a]
            for a in range(nw - 1, -1, -1):
                acc = mu[a]
                for c in range(a + 1, nw):
                    acc -= S[c, a] * mu[c]
                mu[a] = acc / S[a, a]
            for a in range(nw):
                for b in range(n):
                    p[b] += mu[a] * B[a, b]
        step = 0.0
        scale = 1.0
        for b in range(n):
            step = max(step, abs(p[b]))
            scale = max(scale, abs(x[b]))
        if step <= 1e-11 * scale:
            # at the working set's optimum: done unless a constraint pulls inwards
            worst = -1e-9
            drop = -1
            for a in range(nw):
                m = -mu[a] if w_up[a] else mu[a]
                if m < worst:
                    worst = m
                    drop = a
            if drop < 0:
                return True
            in_w[w_row[drop]] = False
            nw -= 1
            w_row[drop] = w_row[nw]
            w_up[drop] = w_up[nw]
            continue
        alpha = 1.0
        block = -1
        up = False
        for r in range(rows):
            if in_w[r]:
                continue
            ap = _row_dot(r, n, p)
            if ap < -1e-14:
                ar = (lo[r] - _row_dot(r, n, x)) / ap
                if ar < alpha:
                    alpha, block, up = max(ar, 0.0), r, False
            elif ap > 1e-14:
                ar = (hi[r] - _row_dot(r, n, x)) / ap
                if ar < alpha:
                    alpha, block, up = max(ar, 0.0), r, True
        for b in range(n):
            x[b] += alpha * p[b]
        if block >= 0:
            in_w[block] = True
            w_row[nw] = block
            w_up[nw] = up
            nw += 1
    return False


@kernel("i8(i8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:], f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:], i8[:], f8, f8, f8, i8, f8, f8[:, :, :, :], f8[:, :, :, :], f8[:, :], b1[:], i8, f8[:], b1[:])")
def mpc_solve(idx: NDArray[np.int64], gap: Array, d_x: Array, vt: Array, v: Array, at: Array,
              a: Array, u_prev: Array, Phi: Array, GeT: Array, GvT: Array, PsiE: Array,
              PsiV: Array, l0: Array, u0: Array, first_jerk: NDArray[np.int64], k_e: float,
              dv_max: float, e_scale: float, w_levels: int, r_jerk: float, H: Array,
              Hinv: Array, x: Array, warm: NDArray[np.bool_], max_iter: int, first: Array,
              valid: NDArray[np.bool_]) -> int:
    """:class:`picc.sim.laws.mpc.MPC`'s QPs, one per vehicle with a target: the
    terms of :func:`mpc_terms`, the Hessian of the vehicle's weight band
    (``H[j, band]``, its inverse ``Hinv[j, band]``), solved by :func:`_qp` from
    the vehicle's previous solution (``x[j]``, in place, when ``warm[j]``) or
    else from holding its last move.  Writes each vehicle's first move to
    ``first`` and whether it had a target to ``valid``; returns how many QPs
    did not converge."""
    q, _, _, _, lo, hi, has = mpc_terms(idx, gap, d_x, vt, v, at, a, u_prev, Phi, GeT, GvT,
                                        PsiE, PsiV, l0, u0, first_jerk, k_e, dv_max, e_scale,
                                        w_levels, r_jerk)
    m = len(idx)
    n = PsiE.shape[1]
    valid[:] = has
    first[:] = 0.0
    failed = 0
    for j in range(m):
        if not valid[j]:
            warm[j] = False
            continue
        i = idx[j]
        band = int(np.rint(min(abs(gap[i] - d_x[i]) / e_scale, 1.0) * w_levels))
        qj = q[j * n:(j + 1) * n]
        lj = lo[j * 2 * n:(j + 1) * 2 * n]
        hj = hi[j * 2 * n:(j + 1) * 2 * n]
        xj = x[j]
        ok = warm[j]
        if ok:                                  # the previous solution, if still feasible
            for r in range(2 * n):
                ar = _row_dot(r, n, xj)
                if ar < lj[r] - 1e-9 or ar > hj[r] + 1e-9:
                    ok = False
                    break
        if not ok:
            for k in range(n):
                xj[k] = u_prev[j]
        if _qp(H[j, band], Hinv[j, band], qj, lj, hj, xj, max_iter):
            first[j] = xj[0]
            warm[j] = True
        else:
            failed += 1
            first[j] = u_prev[j]                # keep the last move
            warm[j] = False
    return failed
