"""The low-level layer's view of the world: V2V beacons and a forward range
sensor, feeding the distance functions ``dist_x``, ``dist_y`` and ``speed``.

* **Beacons** (the paper: "each vehicle broadcasting out its current
  position at every simulation step"): every ``beacon_period_s`` each vehicle
  sends its Frenet position, speed, actual and controller acceleration (as
  Plexe's platooning beacons do) and whether it leads a platoon.  A receiver reads a sender's last beacon if the two were within
  ``radio_range_m`` (along the road) when it was sent, and extrapolates it to
  the present at the beaconed speed.  A beacon is lost with probability
  ``beacon_loss`` (seeded).  The medium is modelled here as arrays — one
  table of last beacons per sender — so its cost grows with the fleet, not
  with its square.  Beacons are not π messages: their bus load is reported
  separately from the CAN buses' (``beacon_load`` in the summary).
* **Forward range sensor** (the paper's forward-facing laser): the gap to the
  nearest vehicle ahead whose body overlaps the own laterally, within
  ``laser_range_m``, exact and current.  It looks at the next
  :data:`LASER_CANDIDATES` vehicles in road order.

``dist_x(L)`` (own front to L's rear, along the road) uses the laser when it
sees L, else L's beacon; ``dist_y(L)`` is the own offset from the centre of
L's lane; a vehicle not heard from reads NaN, which makes every guard false.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from picc.runtime.values import Vid
from picc.sim import kernel
from picc.sim.road import Road

Array = NDArray[np.float64]
LASER_CANDIDATES = 4
BEACON_EXPIRY_S = 1.0      # a silent vehicle's last beacon is forgotten once this old
NAN = float("nan")

class Sensing:
    """Beacons and laser readings for all vehicles, refreshed by the loop."""

    def __init__(self, road: Road, front_m: Array, rear_m: Array, width_m: Array,
                 groups: NDArray[np.int64], addresses: NDArray[np.int64],
                 radio_range_m: float, laser_range_m: float, beacon_loss: float,
                 rng: np.random.Generator) -> None:
        n = len(front_m)
        self.road = road
        self.front = front_m
        self.rear = rear_m
        self.width = width_m
        self.groups = groups
        self.radio = radio_range_m
        self.laser_range = laser_range_m
        self.loss = beacon_loss
        self.rng = rng
        self.index: dict[tuple[int, int], int] = {
            (int(g), int(a)): i for i, (g, a) in enumerate(zip(groups, addresses))}
        # per vehicle: address -> index in its group (what lookup reads)
        by_group: dict[int, dict[int, int]] = {}
        for (g, a), i in self.index.items():
            by_group.setdefault(g, {})[a] = i
        self._peers = [by_group[int(g)] for g in groups]
        # last beacon of each sender
        self.b_s = np.full(n, np.nan)
        self.b_d = np.full(n, np.nan)
        self.b_v = np.full(n, np.nan)
        self.b_a = np.full(n, np.nan)
        self.b_u = np.full(n, np.nan)
        self.b_t = np.full(n, -np.inf)
        self.b_leader = np.zeros(n, dtype=bool)
        self.beacons_sent = 0
        # vehicles whose radio is off (scenario events): they send no beacon,
        # and the others forget their last one once it is BEACON_EXPIRY_S old
        self.silent = np.zeros(n, dtype=bool)
        self.exit_s = np.full(n, np.inf)
        self.forgotten_t = np.full(n, -np.inf)   # when a forgotten beacon was sent
        self.muted = 0
        # present truth, refreshed each period
        self.t = 0.0
        self.s = np.zeros(n)
        self.d = np.zeros(n)
        self.v = np.zeros(n)
        self.laser_hit = np.full(n, -1, dtype=np.int64)
        self.laser_gap = np.full(n, np.nan)

    # ----------------------------------------------------------- refreshing
    def update(self, t: float, s: Array, d: Array, v: Array) -> None:
        """The vehicles' present positions [m] and speeds [m/s] (own odometry)."""
        self.t, self.s, self.d, self.v = t, s, d, v

    def mute(self, i: int, silent: bool, t: float) -> None:
        """Vehicle ``i``'s radio goes off (``silent``) or on again at ``t``."""
        if bool(self.silent[i]) != silent:
            self.muted += 1 if silent else -1
        self.silent[i] = silent

    def beacon(self, t: float, s: Array, d: Array, v: Array, a: Array, u: Array,
               leader: NDArray[np.bool_]) -> None:
        """Every vehicle beacons now (position, speed, actual and controller
        acceleration, leader flag); lost beacons keep the previous one."""
        if self.muted:
            self._beacon_some(t, s, d, v, a, u, leader, ~self.silent)
            stale = self.silent & np.isfinite(self.b_t) & (t - self.b_t > BEACON_EXPIRY_S)
            if stale.any():                 # a radio off for long: no longer heard
                self.forgotten_t = np.where(stale, self.b_t, self.forgotten_t)
                self.b_s = np.where(stale, np.nan, self.b_s)
                self.b_d = np.where(stale, np.nan, self.b_d)
                self.b_v = np.where(stale, np.nan, self.b_v)
                self.b_a = np.where(stale, np.nan, self.b_a)
                self.b_u = np.where(stale, np.nan, self.b_u)
                self.b_t = np.where(stale, -np.inf, self.b_t)
            return
        if self.loss == 0.0:
            self.b_s, self.b_d, self.b_v, self.b_a = s, d, v.copy(), a.copy()
            self.b_u = u.copy()
            self.b_t = np.full(len(s), t)
            self.b_leader = leader.copy()
            self.beacons_sent += len(s)
            return
        self._beacon_some(t, s, d, v, a, u, leader, self.rng.random(len(s)) >= self.loss)

    def beaconed(self, s: Array, d: Array, v: Array, a: Array, u: Array, t: Array,
                 leader: NDArray[np.bool_]) -> None:
        """Every vehicle has beaconed, none lost (what :meth:`beacon` does then, its
        arrays already written: ``t`` the time for each)."""
        self.b_s, self.b_d, self.b_v, self.b_a, self.b_u, self.b_t = s, d, v, a, u, t
        self.b_leader = leader
        self.beacons_sent += len(s)

    def _beacon_some(self, t: float, s: Array, d: Array, v: Array, a: Array, u: Array,
                     leader: NDArray[np.bool_], sent: NDArray[np.bool_]) -> None:
        if self.muted and self.loss > 0.0:
            sent = sent & (self.rng.random(len(s)) >= self.loss)
        self.b_s = np.where(sent, s, self.b_s)
        self.b_d = np.where(sent, d, self.b_d)
        self.b_v = np.where(sent, v, self.b_v)
        self.b_a = np.where(sent, a, self.b_a)
        self.b_u = np.where(sent, u, self.b_u)
        self.b_t = np.where(sent, t, self.b_t)
        self.b_leader = np.where(sent, leader, self.b_leader)
        self.beacons_sent += int(sent.sum())

    def scan(self) -> None:
        """The forward range sensor of every vehicle (the next
        :data:`LASER_CANDIDATES` vehicles in road order, all at once; compiled:
        :func:`picc.sim.kernel.scan`)."""
        kernel.scan(self.s, self.d, self.front, self.rear, self.width, self.laser_range,
                    LASER_CANDIDATES, self.laser_hit, self.laser_gap)

    # ------------------------------------------------------------- reading
    def lookup(self, i: int, vid: object) -> int:
        """The index of the vehicle ``vid`` names in ``i``'s group, or −1."""
        if not isinstance(vid, Vid):
            return -1
        return self._peers[i].get(vid.addr, -1)

    def heard(self, i: int, j: int) -> bool:
        """Has ``i`` a beacon from ``j`` (sent within radio range)?"""
        return (j != i and math.isfinite(self.b_t[j])
                and abs(self.b_s[j] - self.s[i]) <= self.radio)

    def target_state(self, i: int, j: int) -> tuple[float, float, float, float]:
        """(gap [m], speed [m/s], accel [m/s²], d [m]) of ``j`` as ``i`` senses it."""
        if j < 0:
            return NAN, NAN, NAN, NAN
        if self.laser_hit[i] == j:
            v_j = float(self.b_v[j])
            return (float(self.laser_gap[i]), v_j if math.isfinite(v_j) else float(self.v[j]),
                    _nan_to_num(float(self.b_u[j])), float(self.d[j]))
        if not self.heard(i, j):
            return NAN, NAN, NAN, NAN
        age = self.t - self.b_t[j]
        s_j = self.b_s[j] + self.b_v[j] * age
        gap = (s_j - self.rear[j]) - (self.s[i] + self.front[i])
        return float(gap), float(self.b_v[j]), float(self.b_u[j]), float(self.b_d[j])

    def exit_at(self, i: int) -> None:
        """Vehicle ``i``'s exit is where it is now (a scenario's ``leave`` event)."""
        self.exit_s[i] = self.s[i]

    def exit_dist(self, i: int) -> float:
        """How far along the road vehicle ``i``'s exit is (m; negative once passed,
        +inf for a vehicle with none)."""
        return float(self.exit_s[i] - self.s[i])

    def beacon_age(self, i: int, vid: object) -> float:
        """How long ago (s) ``i`` last heard a beacon of ``vid``; +inf for a
        vehicle it has not heard (out of radio range, radio off for long)."""
        j = self.lookup(i, vid)
        if j < 0 or j == i:
            return math.inf
        if self.heard(i, j):
            return float(self.t - self.b_t[j])
        if not np.isfinite(self.b_t[j]) and np.isfinite(self.forgotten_t[j]):
            return float(self.t - self.forgotten_t[j])     # silent since
        return math.inf

    def dist_x(self, i: int, vid: object) -> float:
        return self.target_state(i, self.lookup(i, vid))[0]

    def dist_y(self, i: int, vid: object) -> float:
        d_j = self.target_state(i, self.lookup(i, vid))[3]
        if not math.isfinite(d_j):
            return NAN
        # Road.lane_of and lane_centre for one value (np.rint and round both
        # round half to even)
        road = self.road
        lane = min(max(round(d_j / road.lane_width_m), 0), road.lanes - 1)
        return float(self.d[i]) - lane * road.lane_width_m

def _nan_to_num(x: float) -> float:
    """``np.nan_to_num`` of one float: NaN is 0, an infinity the largest float."""
    if math.isfinite(x):
        return x
    return 0.0 if math.isnan(x) else math.copysign(sys.float_info.max, x)


class VehicleObservations:
    """What one vehicle's guards read (``picc.runtime.ir.Observations``)."""

    __slots__ = ("_table", "i", "sensing")

    def __init__(self, sensing: Sensing, i: int) -> None:
        self.sensing = sensing
        self.i = i
        self._table: dict[str, Callable[..., float]] = {
            "dist_x": lambda vid: sensing.dist_x(i, vid),
            "dist_y": lambda vid: sensing.dist_y(i, vid),
            "speed": lambda: float(sensing.v[i]),
            "exit_dist": lambda: sensing.exit_dist(i),
            "beacon_age": lambda vid: sensing.beacon_age(i, vid),
        }

    def observe(self, name: str, *args: object) -> float:
        fn = self._table.get(name)
        if fn is None:
            raise KeyError(f"the simulator has no observable {name!r}")
        return fn(*args)

def targets(sen: Sensing, i_all: NDArray[np.int64], tgt: NDArray[np.int64]) -> tuple[Array, Array, Array, Array]:
    """Vectorised :meth:`Sensing.target_state` for vehicles ``i_all`` towards ``tgt``
    (−1: none): (gap, speed, accel, d) arrays, NaN where not sensed."""
    return kernel.targets(i_all, tgt, sen.t, sen.s, sen.front, sen.rear, sen.b_s, sen.b_v,
                          sen.b_u, sen.b_d, sen.b_t, sen.radio, sen.laser_hit, sen.laser_gap,
                          sen.v, sen.d)
