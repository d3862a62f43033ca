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

import numba
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@numba.njit(cache=True)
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


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def advance(X: Array, tgt: Array, inv_wb: Array, inv_lag: Array, rate: Array, dt: float,
            k: int, pi: NDArray[np.int64], pj: NDArray[np.int64], front: Array, rear: Array,
            width: Array) -> tuple[Array, NDArray[np.bool_]]:
    """``k`` RK4 steps of ``dt`` from ``X`` (6, N) with ``tgt`` = [δ_cmd, a_cmd] (2, N)
    held; returns the new state and ``hits`` (k, P): did pair ``(pi[p], pj[p])``
    overlap after step ``s``."""
    n = X.shape[1]
    Xc = X.copy()
    k1 = np.empty_like(X)
    k2 = np.empty_like(X)
    k3 = np.empty_like(X)
    k4 = np.empty_like(X)
    St = np.empty_like(X)
    C = np.empty((2, 4, 2))
    hits = np.zeros((k, len(pi)), dtype=np.bool_)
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
            hits[step, p] = _overlap(Xc, pi[p], pj[p], front, rear, width, C)
    return Xc, hits
