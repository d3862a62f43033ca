"""Metrics of a platoon study (``docs/sources.md``,
"Metrics a platoon study reports"), accumulated by the loop every law period.

* collisions: overlap of the cars' oriented rectangles (separating-axis test
  on the pairs that are near in road order);
* minimum gap (forward range sensor: the vehicle ahead that overlaps
  laterally), minimum time headway (gap / own speed), minimum time to
  collision (gap / closing speed, while closing);
* per follower, while it is in the Follower automaton's ``Follow`` mode: the
  spacing error e = dist_x(L) − d_x, its maximum and RMS, and the ratio of its
  maximum to its predecessor's (string stability: ratios ≤ 1);
* per vehicle: peak |acceleration| and |jerk| (actual, at the law period), time
  in actuator saturation (the commanded acceleration clipped by the car).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from picc.sim import kernel

Array = NDArray[np.float64]
PAIR_CANDIDATES = 3


def corners(x: Array, y: Array, psi: Array, front: Array, rear: Array,
            width: Array) -> Array:
    """(N, 4, 2) rectangle corners; the reference point is the rear axle."""
    c, s = np.cos(psi), np.sin(psi)
    lon = np.stack([front, front, -rear, -rear], axis=1)
    lat = np.stack([width, -width, -width, width], axis=1) * 0.5
    px = x[:, None] + lon * c[:, None] - lat * s[:, None]
    py = y[:, None] + lon * s[:, None] + lat * c[:, None]
    return np.stack([px, py], axis=2)


def overlap(A: Array, B: Array) -> NDArray[np.bool_]:
    """Do rectangles A[k] and B[k] (each (K, 4, 2)) overlap? Separating-axis test."""
    hit = np.ones(len(A), dtype=bool)
    for R in (A, B):
        for e in (1, 3):
            axis = R[:, e] - R[:, 0]
            pa = np.einsum("kij,kj->ki", A, axis)
            pb = np.einsum("kij,kj->ki", B, axis)
            sep = (pa.max(1) < pb.min(1)) | (pb.max(1) < pa.min(1))
            hit &= ~sep
    return hit


@dataclass
class Metrics:
    """Running metrics over a run."""

    n: int
    floor_m: float
    collisions: list[tuple[float, int, int]] = field(default_factory=list)
    min_gap_m: float = float("inf")
    min_gap_at: tuple[float, int] = (0.0, -1)
    min_headway_s: float = float("inf")
    min_ttc_s: float = float("inf")
    below_floor_s: float = 0.0
    _colliding: set[tuple[int, int]] = field(default_factory=set)

    def __post_init__(self) -> None:
        n = self.n
        self.veh_min_gap = np.full(n, np.inf)
        self.peak_accel = np.zeros(n)
        self.peak_brake = np.zeros(n)
        self.peak_jerk = np.zeros(n)
        self.sat_time = np.zeros(n)
        self.err_max = np.zeros(n)
        self.err_sq = np.zeros(n)
        self.err_n = np.zeros(n)
        self._first = True
        self._a_prev = np.zeros(n)
        self._v_prev = np.zeros(n)

    def record(self, t: float, dt: float, s: Array, d: Array, x: Array, y: Array, psi: Array,
               v: Array, a: Array, front: Array, rear: Array, width: Array,
               laser_gap: Array, laser_hit: NDArray[np.int64], saturated: NDArray[np.bool_],
               follow_err: Array, collide: bool = True) -> None:
        # gaps, headway, time to collision, comfort, saturation, spacing errors
        # (compiled: picc.sim.kernel.record)
        g_min, g_at, hw, ttc, below = kernel.record(
            dt, v, a, laser_gap, laser_hit, saturated, follow_err, self.floor_m, self._first,
            *self.state())
        self.recorded(t, dt, g_min, g_at, hw, ttc, below)
        # collisions among neighbours in road order (the loop passes
        # ``collide=False`` when it checks every plant step: :meth:`contacts`)
        if collide:
            self.collide(t, s, d, x, y, psi, front, rear, width)

    def state(self) -> tuple[Array, ...]:
        """The per-vehicle arrays :func:`picc.sim.kernel.record` updates in place,
        in its order (after ``self.floor_m`` and ``self.first``)."""
        return (self.veh_min_gap, self.peak_accel, self.peak_brake, self.peak_jerk,
                self.sat_time, self.err_max, self.err_sq, self.err_n, self._a_prev,
                self._v_prev)

    @property
    def first(self) -> bool:
        """Whether no period has been recorded yet."""
        return self._first

    def recorded(self, t: float, dt: float, g_min: float, g_at: int, hw: float, ttc: float,
                 below: bool) -> None:
        """The rest of :meth:`record` after the compiled part (its results), but the
        neighbours' collision test."""
        self._first = False
        if g_min < self.min_gap_m:
            self.min_gap_m = float(g_min)
            self.min_gap_at = (t, int(g_at))
        self.min_headway_s = min(self.min_headway_s, hw)
        self.min_ttc_s = min(self.min_ttc_s, ttc)
        if below:
            self.below_floor_s += dt

    def near_pairs(self, s: Array, d: Array, v: Array, front: Array, rear: Array,
                   width: Array, a_max: Array, horizon_s: float,
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The pairs that could touch within ``horizon_s`` [s]: every pair of cars
        (not only :meth:`collide`'s next few in road order) within its margins
        widened by how far the two can
        move towards each other meanwhile (along the road |v_i − v_j| T +
        ½ (a_i + a_j) T², across it (v_i + v_j + (a_i + a_j) T) T, with ``a_max``
        each car's largest acceleration or braking [m/s²]).  Every other pair
        stays apart, so checking these after every plant step misses no contact."""
        if len(s) < 2:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        cap = 4 * len(s) + 16
        while True:
            pi = np.empty(cap, dtype=np.int64)
            pj = np.empty(cap, dtype=np.int64)
            m = kernel.near_pairs(s, d, v, front, rear, width, a_max, horizon_s, pi, pj)
            if m <= cap:
                return pi[:m], pj[:m]
            cap = m

    def contacts(self, t0: float, dt: float, pi: NDArray[np.int64], pj: NDArray[np.int64],
                 hits: NDArray[np.bool_]) -> None:
        """Contacts after each of ``len(hits)`` plant steps, the first ending at ``t0``:
        ``hits[k, p]`` tells whether pair ``(pi[p], pj[p])`` overlapped then."""
        if not len(pi) or not hits.any():
            self._colliding = set()
            return
        for k in range(hits.shape[0]):
            now: set[tuple[int, int]] = set()
            for p in np.flatnonzero(hits[k]):
                a_, b_ = int(pi[p]), int(pj[p])
                key = (min(a_, b_), max(a_, b_))
                now.add(key)
                if key not in self._colliding:
                    self.collisions.append((t0 + k * dt, key[0], key[1]))
            self._colliding = now

    def apart(self) -> None:
        """:meth:`contacts` of plant steps after which no pair overlapped."""
        self._colliding = set()

    def collide(self, t: float, s: Array, d: Array, x: Array, y: Array, psi: Array,
                front: Array, rear: Array, width: Array) -> None:
        """Collisions at ``t`` among neighbours in road order (the first period's
        test, before any plant step is checked by :meth:`contacts`)."""
        n = len(s)
        if n < 2:
            return
        order = np.argsort(s, kind="stable")
        pairs_i, pairs_j = [], []
        for k in range(1, PAIR_CANDIDATES + 1):
            i = order[:-k]
            j = order[k:]
            near = ((s[j] - rear[j]) - (s[i] + front[i]) < 1.0) & \
                (np.abs(d[j] - d[i]) < 0.5 * (width[i] + width[j]) + 0.5)
            pairs_i.append(i[near])
            pairs_j.append(j[near])
        pi = np.concatenate(pairs_i)
        pj = np.concatenate(pairs_j)
        now: set[tuple[int, int]] = set()
        if len(pi):
            C = corners(x, y, psi, front, rear, width)
            hit = overlap(C[pi], C[pj])
            for a_, b_ in zip(pi[hit], pj[hit]):
                key = (int(min(a_, b_)), int(max(a_, b_)))
                now.add(key)
                if key not in self._colliding:
                    self.collisions.append((t, key[0], key[1]))
        self._colliding = now

    def spacing(self) -> tuple[Array, Array]:
        """(max |e|, RMS e) per vehicle; NaN for vehicles never following."""
        mx = np.where(self.err_n > 0, self.err_max, np.nan)
        rms = np.where(self.err_n > 0, np.sqrt(self.err_sq / np.maximum(self.err_n, 1)), np.nan)
        return mx, rms
