"""The loop: it owns time.  Each plant step (``timing.plant_dt_s``, 10 ms by
default) it does, in this order, what is due:

1. **beacons** (every ``radio.beacon_period_s``): each vehicle beacons its position;
2. **control period** (``timing.control_period_s``, 100 ms): every
   vehicle's generated controller steps (takes in what its bus delivered,
   runs its π-processes, steps its automaton, hands out its frames) on what
   its sensors last reported; service requests are answered by the join
   rule; then each CAN bus is advanced to the next control period; the trace
   is recorded;
   **law period** (``timing.law_period_s``, 50 ms; the control period is a
   multiple of it): the sensors are refreshed, then the **laws**: each
   vehicle's mode names a law per axis, which the scenario binds to an
   implementation (MPC solves at ``timing.mpc_period_s``, 100 ms, and holds
   its move between solves); commands are computed from the sensors and
   clipped to the car's limits; the metrics are recorded;
3. **plant**: one RK4 step of every vehicle at once — in effect: the plant
   is advanced lazily, up to the next step whose state is read, in one call
   of the compiled kernel (:meth:`plant.Integrator.advance`), which checks
   the pairs of cars that could touch after every plant step.

Plant, controllers and loop stay apart: the plant is
:mod:`picc.sim.plant`'s pure functions, the controllers are the generated
``VehicleController`` objects (composed, never subclassed), and nothing
here reads the wall clock except to report how long the run took.  Same
scenario and seed: the same trace, bit for bit.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from picc.runtime.io import StepOutput
from picc.runtime.memory import MemoryTransport
from picc.runtime.transport import Broadcast, Endpoint, Message, Offer, Taken, Withdraw
from picc.runtime.values import Vid
from picc.sim import kernel, plant
from picc.sim.compiled import Controllers
from picc.sim.joinrule import JoinRule, target_lanes
from picc.sim.laws.base import LongInputs
from picc.sim.laws.cruise import Cruise
from picc.sim.laws.lateral import LaneFollow
from picc.sim.laws.mpc import MPC
from picc.sim.laws.pid import PID
from picc.sim.metrics import Metrics
from picc.sim.scenario import Scenario
from picc.sim.sensors import LASER_CANDIDATES, Sensing, VehicleObservations

Array = NDArray[np.float64]
JOIN_SERVICES = ("join_ok", "check_join")
# False: every period on the general path, the reference the fast paths are
# tested against (tests/sim/test_loop_fast.py)
FAST_PATHS = True
# False: the garbage collector passes over the setup's objects too (_FrozenSetup)
FREEZE_SETUP = True
# False: every vehicle stepped every period, idle or not (the reference the
# skipping of idle vehicles is tested against)
IDLE_SKIP = True


class CountingEndpoint:
    """Wraps a vehicle's endpoint and counts the π messages it hands out and gets.

    While ``silent`` (a scenario event: the vehicle's radio is off) what it
    sends is counted apart: the radio itself is cut by :func:`_transports`,
    which puts the vehicle out of everyone's range, so its frames reach nobody
    and nobody's reach it (the CAN layer retransmits as over any lossy link
    and gives up after ``Reliability.give_up_s``).
    """

    __slots__ = ("_received", "address", "failed", "inner", "poll", "sent", "sent_to",
                 "sent_while_silent", "silent")

    def __init__(self, inner: Endpoint, *, counts: bool = False) -> None:
        self.inner = inner
        self.address = inner.address
        self.failed: Callable[[], Sequence[Offer | Taken | Withdraw]] = inner.failed
        # an endpoint that ``counts`` the π messages it delivers itself (a CAN
        # endpoint's stats.delivered) is polled directly: one call less per
        # vehicle and period
        self._received: int | None = None if counts else 0
        self.poll: Callable[[float], Sequence[Message]] = \
            inner.poll if self._received is None else self._poll
        self.sent = 0
        self.sent_to: dict[int, int] = {}
        self.silent = False
        self.sent_while_silent = 0

    @property
    def received(self) -> int:
        """The π messages the vehicle got so far."""
        if self._received is None:
            return int(self.inner.stats.delivered)  # type: ignore[attr-defined]
        return self._received

    def send(self, message: Message, now: float) -> None:
        if self.silent:
            self.sent_while_silent += 1
        self.sent += 1
        if not isinstance(message, Broadcast):
            self.sent_to[message.dst] = self.sent_to.get(message.dst, 0) + 1
        self.inner.send(message, now)

    def _poll(self, now: float) -> Sequence[Message]:
        got = self.inner.poll(now)
        assert self._received is not None
        self._received += len(got)
        return got


@dataclass
class JoinRecord:
    """One joiner's join: times of its phases [s] and what it took."""

    joiner: int
    requested_at: float | None = None           # first join_ok request
    picked: int | None = None                   # the follower it merges in front of
    expected_leader: int | None = None          # the picked follower's leader then
    align_at: float | None = None               # InitiateJoin
    wait_at: float | None = None                # WaitForSpace
    merge_at: float | None = None               # Merge
    done_at: float | None = None                # became a Follower
    aborted_at: float | None = None             # gave the join up (the join_abort command)
    peak_gap_m: float = 0.0                     # largest space opened in the target lane
    answers: list[tuple[float, int, bool]] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        return self.done_at is not None


@dataclass
class Trace:
    """Per control period, per vehicle (arrays of shape (periods, N)).

    ``cols`` maps each column's name to its arrays, one per period.  The
    loop adds a period with :meth:`add_state`: one copy of the plant's state
    matrix (its rows named in ``rows``) and a copy of each of ``extras``'
    arrays; the state's rows become their columns when ``cols`` is read."""

    t: list[float] = field(default_factory=list)
    mode: list[list[str]] = field(default_factory=list)
    role: list[list[str]] = field(default_factory=list)
    leader: list[list[int]] = field(default_factory=list)
    # the plant state's named rows, and the names of add_state's other arrays
    rows: dict[str, int] = field(default_factory=dict)
    extras: tuple[str, ...] = ()
    _cols: dict[str, list[Array]] = field(default_factory=dict, repr=False)
    _states: list[Array] = field(default_factory=list, repr=False)

    @property
    def cols(self) -> dict[str, list[Array]]:
        if self._states:
            states, self._states = self._states, []
            for name, r in self.rows.items():
                self._cols[name].extend([x[r] for x in states])
        return self._cols

    def add(self, t: float, **arrays: Array) -> None:
        self.t.append(t)
        cols = self.cols
        for k, v in arrays.items():
            col = cols.get(k)
            if col is None:
                col = cols[k] = []
            col.append(v.copy())

    def add_state(self, t: float, state: Array, extras: tuple[Array, ...]) -> None:
        """A period at ``t``: ``state``'s rows and ``extras`` (copied), as
        :meth:`add` of each by its name, in one copy of the state matrix
        (about half the time of a copy per column, for a small fleet)."""
        self.t.append(t)
        cols = self._cols
        if not cols:
            for name in self.rows:
                cols[name] = []
        self._states.append(state.copy())
        for name, v in zip(self.extras, extras):
            col = cols.get(name)
            if col is None:
                col = cols[name] = []
            col.append(v.copy())

    def array(self, name: str) -> Array:
        return np.array(self.cols[name])


@dataclass
class Result:
    """Everything a run produced."""

    scenario: Scenario
    seed: int
    sim_time_s: float
    wall_time_s: float
    setup_s: float                  # of which building the run (controllers, buses, laws)
    loop_s: float                   # and the loop itself (wall_time_s - setup_s)
    loop_cpu_s: float               # the loop's CPU time (time.process_time)
    loop_started: float             # time.perf_counter() when the loop began
    names: list[str]
    trace: Trace
    joins: list[JoinRecord]
    metrics: Metrics
    bus_stats: list[Any]
    can_frames: list[Any]
    final_roles: list[str]
    final_leaders: list[int]
    final_modes: list[str]
    messages_sent: list[int]
    messages_received: list[int]
    sent_to: list[dict[int, int]]
    beacons_sent: int
    plant_steps: int
    control_periods: int
    mpc_solves: int
    mpc_failures: int
    unanswered_services: list[tuple[float, int, str]]
    d_x: Array
    events: list[tuple[float, int, str]] = field(default_factory=list)   # (t, vehicle, kind)
    pi_stats: list[dict[str, Any]] = field(default_factory=list)       # each controller's Stats
    sent_while_silent: list[int] = field(default_factory=list)
    endpoint_stats: list[dict[str, Any]] = field(default_factory=list)   # per vehicle (CAN)
    attacks_injected: dict[str, int] = field(default_factory=dict)       # frames, by attack
    secured: bool = False
    # vehicle-periods in which an idle vehicle was not stepped (counted as stepped)
    idle_periods: int = 0


# a silent vehicle is placed this far down the road for the radio's range test,
# each at its own distance (so that two silent vehicles do not hear each other)
_OUT_OF_RANGE_M = 1e15


def _transports(sc: Scenario, ctl: Controllers | None, s_now: Callable[[], Array],
                index: dict[tuple[int, int], int], seed: int, keep_frames: bool,
                frames: list[Any], silent: NDArray[np.bool_]) -> tuple[dict[int, Any], list[Any]]:
    """One bus (V2V medium) per group of vehicles."""
    groups = sorted({v.group for v in sc.vehicles})
    buses: dict[int, Any] = {}
    advance: list[Any] = []
    for g in groups:
        def position(addr: int, g: int = g) -> float:
            i = index[(g, addr)]
            if silent[i]:                   # radio off: out of everyone's range
                return _OUT_OF_RANGE_M * (i + 1)
            return float(s_now()[i])
        if sc.transport == "memory" or ctl is None:
            tr = MemoryTransport(sc.radio_range_m, position)
            tr.keep_log = False
            buses[g] = tr
        else:
            from picc.can.simbus import Faults, SimBus
            kw: dict[str, float] = {}
            for f in sc.faults:
                kind = str(f.get("kind", ""))
                if kind in ("loss", "delay", "duplicate", "corrupt"):
                    kw[kind] = float(f.get("probability", 0.0))
                if kind == "delay":
                    kw["delay_s"] = float(f.get("delay_s", 0.01))
            bus = SimBus(sc.bitrate, seed=seed * 1000 + g, faults=Faults(**kw),
                         radio_range_m=sc.radio_range_m, position=position,
                         name=f"v2v{g}")
            if keep_frames:
                def listen(msg: Any, g: int = g) -> None:
                    frames.append((g, msg))
                bus.add_listener(listen)
            buses[g] = bus
            advance.append(bus)
    return buses, advance


class _FrozenSetup:
    """Keeps what a run's setup built (controllers, endpoints, buses: hundreds
    of objects per vehicle) out of the cyclic garbage collector's passes while
    the loop runs (``gc.freeze``), and gives them back after it: they live as
    long as the run, and a full collection over a fleet's of them cost 12 %
    of a 5,000-vehicle loop.  Only where nothing else has frozen objects
    (``gc.unfreeze`` would thaw those too)."""

    def __init__(self) -> None:
        self.frozen = False

    def freeze(self) -> None:
        if FREEZE_SETUP and gc.isenabled() and gc.get_freeze_count() == 0:
            gc.freeze()
            self.frozen = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.frozen:
            gc.unfreeze()
            self.frozen = False


def run(sc: Scenario, ctl: Controllers, *, seed: int | None = None,
        progress: Callable[[float], None] | None = None, keep_frames: bool = False,
        duration_s: float | None = None) -> Result:
    """Run the scenario with the generated controllers ``ctl`` in the loop."""
    with _FrozenSetup() as setup:
        return _run(sc, ctl, seed, progress, keep_frames, duration_s, setup)


def _run(sc: Scenario, ctl: Controllers, seed: int | None,
         progress: Callable[[float], None] | None, keep_frames: bool,
         duration_s: float | None, setup: _FrozenSetup) -> Result:
    wall0 = time.perf_counter()
    seed = sc.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    vs = sc.vehicles
    n = len(vs)
    road = sc.road
    cars = [v.car for v in vs]
    P = plant.PlantParams.of(cars)
    front = np.array([c.front_m for c in cars])
    rear = np.array([c.rear_overhang_m for c in cars])
    width = np.array([c.width_m for c in cars])
    groups = np.array([v.group for v in vs], dtype=np.int64)
    addrs = np.array([v.address for v in vs], dtype=np.int64)
    index = {(int(g), int(a)): i for i, (g, a) in enumerate(zip(groups, addrs))}
    name_idx = sc.by_name()

    xs, ys, hs = zip(*(road.cartesian(v.s_m, v.d_m) for v in vs))
    X = plant.initial_state(np.array(xs), np.array(ys), np.array([v.speed_m_s for v in vs]),
                            np.array(hs))
    integ = plant.make(sc, P, X, seed, sc.duration_s if duration_s is None else duration_s)
    s_arr, d_arr, th_arr, k_arr = road.frenet(X[0], X[1])
    state = {"s": s_arr}

    sensing = Sensing(road, front, rear, width, groups, addrs, sc.radio_range_m,
                      sc.laser_range_m, sc.beacon_loss, rng)
    frames: list[Any] = []
    silent = np.zeros(n, dtype=bool)
    buses, advance = _transports(sc, ctl, lambda: state["s"], index, seed, keep_frames, frames,
                                 silent)
    events = list(sc.events)
    happened: list[tuple[float, int, str]] = []

    # parameters: d_x per vehicle (scenario override, else the spec's default)
    program = ctl.program
    def default_param(role: str, name: str, fallback: float) -> float:
        aut = program.automata.get(program.roles.get(role, ""), None)
        for a in ([aut] if aut else []) + list(program.automata.values()):
            if a is not None and name in a.params:
                return float(a.params[name].default)
        return fallback
    d_x = np.array([v.params.get("d_x", default_param(v.role, "d_x", 10.0)) for v in vs])

    def security(group: int) -> Any:
        return sc.security.for_group(group) if sc.security is not None else None
    attackers = []
    for g, bus in buses.items():
        mine = [a for a in sc.attacks if a.group == g]
        if mine and not isinstance(bus, MemoryTransport):
            from picc.sim.attacks import Attacker
            used = {v.address for v in vs if v.group == g}
            attackers.append(Attacker(bus, ctl.codec, mine, security(g), used, seed * 7919 + g))

    # controllers, composed with the plant through their endpoints and observations
    eps: list[CountingEndpoint] = []
    controllers = []
    for i, v in enumerate(vs):
        bus = buses[v.group]
        inner = bus.endpoint(v.address, ctl.codec, security=security(v.group)) \
            if not isinstance(bus, MemoryTransport) else bus.endpoint(v.address)
        ep = CountingEndpoint(inner, counts=not isinstance(bus, MemoryTransport))
        eps.append(ep)
        leader = Vid(vs[name_idx[v.leader]].address) if v.leader else None
        controllers.append(ctl.controller.VehicleController(
            v.address, v.role, ep, leader=leader, params=v.params or None, trace=False))
    observations = [VehicleObservations(sensing, i) for i in range(n)]
    units = list(zip(range(n), controllers, observations))

    # laws bound per vehicle
    def bound(axis: str, impl: str) -> NDArray[np.int64]:
        return np.array([i for i, v in enumerate(vs) if v.laws[axis] == impl], dtype=np.int64)
    k_ctl = max(1, round(sc.control_period_s / sc.plant_dt_s))
    k_law = max(1, round(sc.law_period_s / sc.plant_dt_s))
    k_mpc = max(1, round(sc.mpc_period_s / sc.plant_dt_s))
    k_bcn = max(1, round(sc.beacon_period_s / sc.plant_dt_s))
    cruise_idx = bound("g_x", "cruise")
    cruise = Cruise(cruise_idx, [vs[i].profile for i in cruise_idx])
    pid = PID(bound("f_x", "pid"), sc.law_period_s)
    mpc_idx = bound("f_x", "mpc")
    mpc = MPC(mpc_idx, P.accel_lag_s[mpc_idx], P.accel_max[mpc_idx], P.brake_max[mpc_idx],
              dt=sc.mpc_period_s)
    lateral = LaneFollow(np.arange(n, dtype=np.int64))

    # joins
    joiners = [i for i, v in enumerate(vs) if v.role == "Joiner"]
    rule = JoinRule(sensing, target_lanes(vs))
    joins = {i: JoinRecord(i) for i in joiners}
    join_of = [joins.get(i) for i in range(n)]
    unanswered: list[tuple[float, int, str]] = []

    # per-vehicle law selection, from the last control period
    lon_law = np.zeros(n, dtype=np.int64)         # 0 none, 1 g_x, 2 f_x
    lat_law = np.zeros(n, dtype=np.int64)         # 0 none, 1 g_y, 2 f_y
    lon_tgt = np.full(n, -1, dtype=np.int64)
    lat_tgt = np.full(n, -1, dtype=np.int64)
    following = np.zeros(n, dtype=bool)           # FollowerHA.Follow: spacing errors count
    roles = [v.role for v in vs]
    modes = [""] * n
    automata = [""] * n
    last_lon: list[Any] = [None] * n              # the law calls and leader register
    last_lat: list[Any] = [None] * n              # ... last looked up
    last_reg: list[Any] = [object()] * n
    leaders = [name_idx[v.leader] if v.leader else -1 for v in vs]
    metrics = Metrics(n, sc.floor_m)
    trace = Trace(rows={"x": plant.X_, "y": plant.Y_, "v": plant.V, "a": plant.A,
                        "steer": plant.DELTA}, extras=("s", "d", "a_cmd", "gap"))
    mpc_out = np.zeros(len(mpc_idx))
    # what the compiled law glue (kernel.longitudinal, kernel.act) writes each
    # law period: arrays passed in cost it less than arrays handed back
    a_cmd, gap, vt, at, ahead_v, ref, head_err, follow_err = (np.zeros(n) for _ in range(8))
    lost = np.zeros(n, dtype=bool)
    target = np.zeros((2, n))
    a_t = target[1]                               # the controller's acceleration (beaconed)
    saturated = np.zeros(n, dtype=bool)
    prev_pid_tgt = np.full(len(pid.idx), -1, dtype=np.int64)
    is_leader = np.array([r == "Leader" for r in roles])
    law_names = {"g_x": 1, "f_x": 2, "g_y": 1, "f_y": 2, "h_y": 3}
    # h_y (leave the lane): the lane beside the one the vehicle was in when the
    # law began, kept as long as the law stays on (across a role change too)
    exit_lane = np.full(n, -1, dtype=np.int64)

    setup.freeze()
    loop_started = time.perf_counter()
    cpu0 = time.process_time()
    setup_s = loop_started - wall0
    duration = sc.duration_s if duration_s is None else duration_s
    steps = round(duration / sc.plant_dt_s)
    dt = sc.plant_dt_s
    periods = 0
    lazy_beacons = sc.beacon_loss == 0.0
    # the plant is advanced lazily, as far as the next step that reads it, in
    # one call of the compiled kernel; it checks the pairs of cars that could
    # touch before the next control period after every plant step
    xk = 0                                        # the plant step X is at
    shape = (front, rear, width)
    a_max = np.maximum(P.accel_max, P.brake_max)
    pairs = metrics.near_pairs(s_arr, d_arr, X[plant.V], front, rear, width, a_max,
                               sc.law_period_s)
    # what kernel.act writes: the near pairs (the last period's are read by the
    # plant steps before it writes the next), the metrics' five results
    pair_i = np.empty(4 * n + 16, dtype=np.int64)
    pair_j = np.empty(4 * n + 16, dtype=np.int64)
    law_res = np.zeros(5)

    def act_bound() -> Callable[..., int]:
        # kernel.act with the arguments that are the same arrays every period
        return partial(kernel.act, a_cmd, ref, head_err, P.wheelbase_m, P.accel_max,
                       P.brake_max, P.steer_max, following, lon_law, gap, d_x, lateral.consts,
                       target, saturated, follow_err, front, rear, width, a_max,
                       sc.law_period_s, sensing.laser_gap, sensing.laser_hit, sc.law_period_s,
                       metrics.floor_m, *metrics.state(), law_res, pair_i, pair_j)
    act = act_bound()
    # kernel.longitudinal likewise (its arrays are never replaced)
    longitudinal = partial(
        kernel.longitudinal, lon_law, lon_tgt, lat_law, lat_tgt, front, rear, sensing.radio,
        sensing.laser_hit, sensing.laser_gap, road.lane_width_m, road.lanes, exit_lane, d_x,
        cruise.idx, cruise.kinds, cruise.table, cruise.consts, pid.idx, pid.integral,
        prev_pid_tgt, pid.consts, a_cmd, gap, vt, at, ahead_v, ref, head_err, lost)

    def sync(k: int) -> None:
        nonlocal X, xk
        if k > xk:
            X, hits = integ.advance(X, target, dt, k - xk, pairs, shape)
            metrics.contacts((xk + 1) * dt, dt, pairs[0], pairs[1], hits)
            xk = k

    # the fast path of a law period's start (kernel.sense: the plant, the
    # Frenet positions, the beacons, the laser in one call), where it computes
    # what the general path does: the bundled plant on a straight road, every
    # beacon sent and none lost, each law period's step a beacon's.  Its
    # arrays are written in place each time (nothing keeps the last period's)
    rk4 = integ if isinstance(integ, plant.Integrator) else None
    fast = (FAST_PATHS and rk4 is not None and road.straight and lazy_beacons
            and k_law % k_bcn == 0)
    f_s, f_d, f_v, f_a, f_u, f_t = (np.zeros(n) for _ in range(6))
    f_leader = np.zeros(n, dtype=bool)
    flat = np.zeros(n)                            # the straight road's heading and curvature

    def sense_bound(hits: NDArray[np.bool_]) -> Callable[..., bool]:
        # kernel.sense with the arguments that are the same arrays every period
        assert rk4 is not None
        return partial(kernel.sense, target, rk4.inv_wb, rk4.inv_lag, rk4.rate, dt, front,
                       rear, width, a_t, is_leader, sensing.laser_range, LASER_CANDIDATES,
                       f_s, f_d, f_v, f_a, f_u, f_t, f_leader, sensing.laser_hit,
                       sensing.laser_gap, hits, f_work)

    f_hits = np.zeros((k_law, 4 * n + 16), dtype=bool)   # grown with the pairs
    # the plant's stages, and the two states the fast path writes by turns (the
    # other is the one it starts from): for a fleet, fresh arrays this large
    # each law period are pages the C library maps and unmaps each time
    f_work = np.empty((5, plant.N_STATE, n))
    f_states = (np.empty((plant.N_STATE, n)), np.empty((plant.N_STATE, n)))
    # bound for the fast path only: another plant (SUMO) has no RK4 constants
    sense: Callable[..., bool] | None = sense_bound(f_hits) if fast else None

    def sense_fast(k: int, t: float) -> None:
        nonlocal X, xk, f_hits, sense
        pi, pj = pairs
        if k - xk > f_hits.shape[0] or len(pi) > f_hits.shape[1]:
            f_hits = np.zeros((max(k - xk, k_law), 2 * len(pi)), dtype=bool)
            sense = sense_bound(f_hits)
        X_new = f_states[0] if X is not f_states[0] else f_states[1]
        assert sense is not None
        touched = sense(X, k - xk, pi, pj, X_new, t)
        if k > xk:
            if touched:
                metrics.contacts((xk + 1) * dt, dt, pi, pj, f_hits[:k - xk, :len(pi)])
            else:
                metrics.apart()
        X, xk = X_new, k
        sensing.beaconed(f_s, f_d, f_v, f_a, f_u, f_t, f_leader)
        sensing.update(t, f_s, f_d, X[plant.V])

    def next_step(k: int) -> int:
        # the next plant step after k with something to do: a law period, the
        # run's last step, an event, a beacon that is built (all of them with
        # beacon loss; without, only the last before a law period)
        nl = (k // k_law + 1) * k_law
        nk = min(nl, steps)
        if not lazy_beacons:
            nk = min(nk, (k // k_bcn + 1) * k_bcn)
        else:
            b = (nl - 1) // k_bcn * k_bcn
            if b > k and b + k_bcn > nl:
                nk = min(nk, b)
        if events:
            t_ev = events[0].t_s
            ke = max(k + 1, math.ceil((t_ev - 1e-9) / dt) - 1)
            while ke * dt + 1e-9 < t_ev:
                ke += 1
            nk = min(nk, ke)
        return nk

    def visits() -> Iterator[int]:
        # the plant steps the loop visits; the beacons of the steps skipped
        # (none is built, see next_step) are counted
        k = 0
        while True:
            yield k
            if k >= steps:
                return
            nk = next_step(k)
            if lazy_beacons:
                sensing.beacons_sent += ((nk - 1) // k_bcn - k // k_bcn) * (n - sensing.muted)
            k = nk

    # idle vehicles (Vehicle.idle_commands: nothing to do but the same steady
    # loops' commands, their endpoint quiet) are not stepped while nothing
    # arrives for them: each such step would do what the last did, and they
    # are counted as stepped (Vehicle.skip) when one is stepped again (a frame
    # at its node, an event for it) and at the end.  quiet[i]: the commands
    # of vehicle i's idle period, or None while it is stepped; quiet_from[i]:
    # the number of the first period it was not stepped in
    quiet: list[int | None] = [None] * n
    quiet_from = [0] * n
    idle_ok = [FAST_PATHS and IDLE_SKIP and getattr(e.inner, "quiet", None) is not None
               and hasattr(c, "idle_commands") for e, c in zip(eps, controllers)]
    ep_quiet = [e.inner.quiet if ok else None  # type: ignore[attr-defined]
                for e, ok in zip(eps, idle_ok)]
    frames_for = [e.inner.bus.has_frames if ok else None  # type: ignore[attr-defined]
                  for e, ok in zip(eps, idle_ok)]
    last_ctl_t = 0.0                              # the time of the last control period
    idle_periods = 0

    def wake(i: int, done: int) -> None:
        # vehicle i is stepped again after ``done`` periods: the ones it was
        # not stepped in counted as stepped
        nonlocal idle_periods
        q = quiet[i]
        if q is not None:
            skipped = done - quiet_from[i] + 1
            if skipped > 0:
                controllers[i].skip(skipped, q, last_ctl_t)
                idle_periods += skipped
            quiet[i] = None
            active[block_of[i]] = None

    # a control period group by group: a group's controllers step, then its bus
    # advances, while what they touched is still in the CPU's caches (a
    # fleet's thousands of controllers do not stay there from one pass to the
    # next).  The same work in the same order for each group: a bus carries
    # only its group's frames, and nothing a controller step does reaches
    # another group's bus.  Where a group's vehicles are not one run of
    # indices, or an attacker steps between the controllers and the buses,
    # all controllers step first, then every bus.
    cp = sc.control_period_s
    blocks = _group_blocks(units, groups, buses) if FAST_PATHS and not attackers else None
    by_group = blocks is not None
    if blocks is None:
        blocks = [(units, None)]
    # a block whose bus had nothing queued and nothing on its way when it last
    # advanced (``calm``) delivered no frame then, so none of its idle vehicles
    # has one at its node (each took its frames when last stepped): only its
    # vehicles that are stepped are visited (``active``, in their order; None
    # after one of them went idle or woke), and a block whose vehicles are all
    # idle costs nothing, as most of a fleet's do once the joins are done
    calm = [False] * len(blocks)
    active: list[list[Any] | None] = [None] * len(blocks)
    block_of = [0] * n
    for b, (block, _) in enumerate(blocks):
        for u in block:
            block_of[u[0]] = b

    for k in visits():
        t = k * dt
        law = k % k_law == 0
        control = law and k % k_ctl == 0
        fr = None
        while events and events[0].t_s <= t + 1e-9:
            ev = events.pop(0)
            happened.append((t, ev.vehicle, ev.kind))
            if ev.kind == "leave":
                wake(ev.vehicle, periods)
                # the vehicle's exit is here: its exit_dist reads 0 from now on
                sensing.exit_at(ev.vehicle)
                continue
            wake(ev.vehicle, periods)
            silent[ev.vehicle] = ev.kind == "silent"
            eps[ev.vehicle].silent = bool(silent[ev.vehicle])
            sensing.mute(ev.vehicle, bool(silent[ev.vehicle]), t)
        if fast and law and not sensing.muted:
            sense_fast(k, t)
            s_arr, d_arr, th_arr, k_arr = f_s, f_d, flat, flat
            state["s"] = s_arr
        else:
            if k % k_bcn == 0:
                # without loss only the last beacon before a law period is ever
                # read, so the others are counted but not built
                nxt = -(-k // k_law) * k_law
                if not lazy_beacons or k + k_bcn > nxt:
                    sync(k)
                    fr = road.frenet(X[0], X[1])
                    sensing.beacon(t, fr[0], fr[1], X[plant.V], X[plant.A], a_t, is_leader)
                else:
                    sensing.beacons_sent += n - sensing.muted
            if law:
                sync(k)
                s_arr, d_arr, th_arr, k_arr = fr if fr is not None else road.frenet(X[0], X[1])
                state["s"] = s_arr
                sensing.update(t, s_arr, d_arr, X[plant.V])
                sensing.scan()
        if control:
            periods += 1
            for b, (block, block_bus) in enumerate(blocks):
                if calm[b]:
                    stepped = active[b]
                    if stepped is None:
                        stepped = active[b] = [u for u in block if quiet[u[0]] is None]
                else:
                    stepped = block
                for i, c, obs in stepped:
                    if quiet[i] is not None:
                        if not frames_for[i]():     # type: ignore[misc]
                            continue                # idle, and nothing arrived
                        wake(i, periods - 1)
                    out: StepOutput = c.step(t, obs)
                    # a mode's law calls and the leader register are the same objects
                    # until they change: only then are they looked up again
                    if out.longitudinal is not last_lon[i] or out.lateral is not last_lat[i]:
                        last_lon[i], last_lat[i] = out.longitudinal, out.lateral
                        _apply(i, out, lon_law, lat_law, lon_tgt, lat_tgt, law_names, sensing)
                    if out.role is not roles[i]:
                        roles[i] = out.role
                        is_leader[i] = out.role == "Leader"
                    if out.mode is not modes[i] or out.automaton is not automata[i]:
                        modes[i], automata[i] = out.mode, out.automaton
                        following[i] = out.automaton == "FollowerHA" and out.mode == "Follow"
                    if c.leader is not last_reg[i]:
                        reg = last_reg[i] = c.leader
                        leaders[i] = sensing.lookup(i, reg) if reg is not None else -1
                    if out.requests:
                        _serve(i, t, out, rule, c, joins, leaders, unanswered)
                    jr = join_of[i]
                    if jr is not None and _join_phases(jr, out, t):
                        join_of[i] = None             # every phase is over: nothing to note
                        jr = None
                    if idle_ok[i] and not out.transitions:
                        # a joiner whose join is under way only if its idle
                        # periods issue no command: then they have nothing
                        # for its record (no transition, its role as now)
                        idle = c.idle_commands()
                        if idle is not None and (jr is None or idle == 0) \
                                and ep_quiet[i]():   # type: ignore[misc]
                            quiet[i] = idle
                            quiet_from[i] = periods + 1
                            active[b] = None
                if block_bus is not None:
                    calm[b] = not block_bus.busy()
                    block_bus.advance(t + cp)
            for jr in joins.values():
                if jr.picked is not None and jr.align_at is not None and jr.done_at is None \
                        and jr.expected_leader is not None and jr.expected_leader >= 0:
                    f, ldr = jr.picked, jr.expected_leader
                    space = (s_arr[ldr] - rear[ldr]) - (s_arr[f] + front[f])
                    jr.peak_gap_m = max(jr.peak_gap_m, float(space))
            last_ctl_t = t
            for att in attackers:
                att.step(t, t + cp)
            if not by_group:
                for bus in advance:
                    bus.advance(t + cp)
        if law:
            # ---- laws, on what the sensors report: their inputs, the lane an h_y
            # vehicle leaves for, cruise and PID (with the backstop) in one call
            v_now = X[plant.V]
            longitudinal(t, s_arr, d_arr, X[plant.PSI], th_arr, v_now, sensing.b_s, sensing.b_v,
                         sensing.b_u, sensing.b_d, sensing.b_t)
            # f_x on a vehicle that nothing senses (its radio is off and the
            # laser does not see it) drives on as g_x would (``lost``): cruising,
            # with the forward backstop, rather than holding its speed blind
            if len(mpc_idx):
                if k % k_mpc == 0:
                    mpc_inp = LongInputs(t, v_now, X[plant.A],
                                         np.where(lon_law == 2, gap, np.nan), vt, at, d_x)
                    mpc_out = mpc.compute(mpc_inp)
                a_cmd[mpc_idx] = np.where((lon_law[mpc_idx] == 2) & ~lost[mpc_idx], mpc_out,
                                          a_cmd[mpc_idx])
            # ---- the commands, the pairs that could touch by the next law
            # period, the metrics: one call (kernel.act)
            n_pairs = act(v_now, d_arr, k_arr, s_arr, X[plant.A], metrics.first)
            if rk4 is None:                       # the bundled plant steers by target[0]
                integ.lane_reference(ref)
            if n_pairs <= len(pair_i):
                pairs = (pair_i[:n_pairs], pair_j[:n_pairs])
            else:                                 # more than ever before: larger arrays
                pairs = metrics.near_pairs(s_arr, d_arr, v_now, front, rear, width, a_max,
                                           sc.law_period_s)
                pair_i = np.empty(2 * n_pairs, dtype=np.int64)
                pair_j = np.empty(2 * n_pairs, dtype=np.int64)
                act = act_bound()
            g_min, g_at, hw, ttc, below = law_res.tolist()
            metrics.recorded(t, sc.law_period_s, g_min, int(g_at), hw, ttc, below != 0.0)
            if k == 0:
                metrics.collide(t, s_arr, d_arr, X[0], X[1], X[plant.PSI], front, rear, width)
        if control:
            trace.add_state(t, X, (s_arr, d_arr, a_cmd, sensing.laser_gap))
            trace.mode.append(list(modes))
            trace.role.append(list(roles))
            trace.leader.append(list(leaders))
            if progress is not None:
                progress(t)
    for i in range(n):
        wake(i, periods)
    sync(steps)
    loop_end = time.perf_counter()
    loop_cpu = time.process_time() - cpu0

    bus_stats = [b.stats() for b in advance]
    for b in advance:
        b.close()
    integ.close()
    injected: dict[str, int] = {}
    for att in attackers:
        for kind, n in att.injected.items():
            injected[kind] = injected.get(kind, 0) + n
    ep_stats = [e.inner.stats.as_dict() if hasattr(e.inner, "stats") else {} for e in eps]
    return Result(
        scenario=sc, seed=seed, sim_time_s=steps * dt, wall_time_s=loop_end - wall0,
        setup_s=setup_s, loop_s=loop_end - loop_started, loop_cpu_s=loop_cpu,
        loop_started=loop_started,
        names=[v.name for v in vs], trace=trace, joins=list(joins.values()), metrics=metrics,
        bus_stats=bus_stats, can_frames=frames, final_roles=list(roles),
        final_leaders=list(leaders), final_modes=list(modes),
        messages_sent=[e.sent for e in eps], messages_received=[e.received for e in eps],
        sent_to=[dict(e.sent_to) for e in eps],
        beacons_sent=sensing.beacons_sent, plant_steps=steps, control_periods=periods,
        mpc_solves=mpc.solves, mpc_failures=mpc.failures, unanswered_services=unanswered,
        d_x=d_x, events=happened, pi_stats=[c.stats.as_dict() for c in controllers],
        sent_while_silent=[e.sent_while_silent for e in eps], endpoint_stats=ep_stats,
        attacks_injected=injected, secured=sc.security is not None, idle_periods=idle_periods)


def _group_blocks(units: list[Any], groups: NDArray[np.int64], buses: dict[int, Any]
                  ) -> list[tuple[list[Any], Any]] | None:
    """The control period's blocks ``(units, bus)``, one per group in the
    order of the buses (the groups sorted), where each group's vehicles are one
    run of indices in that order; else None.  ``bus`` is None for a group on
    the memory transport (nothing to advance)."""
    gs = groups.tolist()
    if gs != sorted(gs):
        return None
    blocks = []
    lo = 0
    for g in sorted(buses):
        hi = lo
        while hi < len(gs) and gs[hi] == g:
            hi += 1
        bus = buses[g]
        blocks.append((units[lo:hi], None if isinstance(bus, MemoryTransport) else bus))
        lo = hi
    return blocks if lo == len(gs) else None


def _apply(i: int, out: StepOutput, lon_law: NDArray[np.int64], lat_law: NDArray[np.int64],
           lon_tgt: NDArray[np.int64], lat_tgt: NDArray[np.int64], codes: dict[str, int],
           sensing: Sensing) -> None:
    lon, lat = out.longitudinal, out.lateral
    lon_law[i] = codes.get(lon.law, 0)
    lat_law[i] = codes.get(lat.law, 0)
    lon_tgt[i] = sensing.lookup(i, lon.target) if lon.target is not None else -1
    lat_tgt[i] = sensing.lookup(i, lat.target) if lat.target is not None else -1


def _serve(i: int, t: float, out: StepOutput, rule: JoinRule, c: Any,
           joins: dict[int, JoinRecord], leaders: list[int],
           unanswered: list[tuple[float, int, str]]) -> None:
    """Vehicle ``i``'s service requests: the join rule answers the join services
    (noted in the joiner's record), the others stay unanswered."""
    for req in out.requests:
        if req.name in JOIN_SERVICES:
            ans = rule.answer(i, t, req.args)
            c.answer(req.token, ans)
            jr = joins.get(i)
            if jr is not None:
                jr.answers.append((t, rule.asked[i][-1][1], bool(ans[0])))
            if jr is not None and jr.requested_at is None:
                jr.requested_at = t
                jr.picked = rule.choice.get(i)
                if jr.picked is not None:
                    jr.expected_leader = leaders[jr.picked]
        else:
            unanswered.append((t, i, req.name))


def _join_phases(jr: JoinRecord, out: StepOutput, t: float) -> bool:
    """Note the phases of the join ``jr`` that ``out`` begins; True once every
    phase has its time (nothing the joiner does later changes the record)."""
    if out.commands and jr.aborted_at is None and jr.done_at is None:
        for name, _ in out.commands:
            if name == "join_abort":
                jr.aborted_at = t
    for ch in out.transitions:
        if ch.to_mode == "InitiateJoin" and jr.align_at is None:
            jr.align_at = t
        elif ch.to_mode == "WaitForSpace" and jr.wait_at is None:
            jr.wait_at = t
        elif ch.to_mode == "Merge" and jr.merge_at is None:
            jr.merge_at = t
    if out.role == "Follower" and jr.done_at is None:
        jr.done_at = t
    return None not in (jr.align_at, jr.wait_at, jr.merge_at, jr.done_at)
