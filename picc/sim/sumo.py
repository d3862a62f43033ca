"""SUMO as the plant (``[scenario] plant = "sumo"``), through libsumo.

The loop stays the same (:mod:`picc.sim.loop`): it hands the plant the held
commands ``[δ_cmd, a_cmd]`` and asks it to advance ``k`` plant steps, the way
it asks the bundled bicycle model (:class:`picc.sim.plant.Integrator`), and it
reads back the same ``(6, N)`` state.  Here the vehicles are SUMO vehicles:

* **network**: a plain ``.nod.xml``/``.edg.xml`` pair (one edge with the
  scenario's lanes and lane width, its shape the road's reference line,
  sampled every :data:`SHAPE_STEP_M` on curved sections) through SUMO's
  ``netconvert``, with coordinates kept as given, so that SUMO's ``(x, y)`` are
  picc's; lane ``k``'s centre lies at ``d = k · lane_width`` as on picc's road;
* **vehicle types**: one per car, with SUMO's own attributes for what SUMO
  models — length, width, mass, ``accel`` (the car's acceleration limit),
  ``decel`` and ``emergencyDecel`` (its braking limit) — and SUMO's ``CC``
  car-following model (Plexe's cruise-control model, part of SUMO) in
  fixed-acceleration mode with its first-order engine lag ``tauEngine`` set
  to the car's actuator lag, so that SUMO integrates the same
  ``ȧ = (a_cmd − a)/τ`` the bundled plant does;
* **each plant step** (SUMO's step length is ``timing.plant_dt_s``): the
  acceleration command goes to SUMO as the vehicle's fixed acceleration
  (set when it changes), SUMO moves every vehicle (ballistic position update),
  and the plant reads back position, heading, speed and acceleration, turning
  SUMO's front-bumper position into picc's rear-axle reference point;
* **lateral**: SUMO does not steer; the lateral law's reference lane becomes a
  SUMO lane change (``changeLane``), carried out over ``[sumo]
  lane_change_s`` seconds; SUMO's own lane changing and safety checks are off
  (``laneChangeMode`` 0, ``speedMode`` 0): picc's controllers drive.

What maps and what does not is in ``docs/sumo.md``.  libsumo runs one
simulation per process; :class:`SumoPlant` closes any earlier one.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import NDArray

from picc.sim.cars import Car
from picc.sim.road import Road

Array = NDArray[np.float64]
SHAPE_STEP_M = 2.0             # sampling of curved sections in the edge's shape [m]
SPEED_CAP_M_S = 70.0           # the lane's speed limit and the types' maxSpeed [m/s]
EDGE = "road"
INSTALL_HINT = ("install the optional SUMO dependencies with "
                "`.venv/bin/pip install -e '.[sumo]'` (PyPI packages libsumo and eclipse-sumo)")


class SumoUnavailable(RuntimeError):
    """libsumo or SUMO's netconvert is not installed."""


def _libsumo() -> Any:
    """libsumo, imported without what its import prints on stdout (a note on the
    pyarrow it was built against, which picc's use of SUMO never touches: it
    would corrupt ``picc simulate --json``)."""
    import contextlib
    import io
    with contextlib.redirect_stdout(io.StringIO()):
        import libsumo
    return libsumo


def available() -> str | None:
    """None if the SUMO plant can run here, else why not (with how to fix it)."""
    try:
        _libsumo()
    except ImportError:
        return f"the SUMO plant needs libsumo, which is not installed: {INSTALL_HINT}"
    if netconvert() is None:
        return f"the SUMO plant needs SUMO's netconvert, which is not installed: {INSTALL_HINT}"
    return None


def netconvert() -> str | None:
    """The netconvert binary: the eclipse-sumo package's, else $SUMO_HOME's, else PATH's."""
    homes = []
    try:
        import sumo  # the eclipse-sumo package
        homes.append(sumo.SUMO_HOME)
    except (ImportError, AttributeError):
        pass
    if os.environ.get("SUMO_HOME"):
        homes.append(os.environ["SUMO_HOME"])
    for home in homes:
        exe = os.path.join(home, "bin", "netconvert")
        if os.access(exe, os.X_OK):
            return exe
    return shutil.which("netconvert")


# ------------------------------------------------------------------ files
def edge_shape(road: Road, s_from: float, s_to: float) -> list[tuple[float, float]]:
    """The edge's shape: the line ``d = (lanes − ½)·lane_width`` from ``s_from`` to
    ``s_to`` (SUMO spreads lanes to the right of an edge's shape, so lane 0's
    centre falls on ``d = 0``); straight runs are one segment."""
    d = (road.lanes - 0.5) * road.lane_width_m
    cuts = {s_from, s_to}
    s0 = 0.0
    for sec in road.sections:
        if sec.curvature_1_m != 0.0:
            n = max(2, math.ceil(sec.length_m / SHAPE_STEP_M))
            cuts.update(s0 + sec.length_m * i / n for i in range(n + 1))
        cuts.update((s0, s0 + sec.length_m))
        s0 += sec.length_m
    pts = []
    for s in sorted(c for c in cuts if s_from <= c <= s_to):
        x, y, _ = road.cartesian(s, d)
        pts.append((x, y))
    return pts


def plain_network(road: Road, s_from: float, s_to: float) -> tuple[str, str]:
    """The ``.nod.xml`` and ``.edg.xml`` texts of the road from ``s_from`` to ``s_to``."""
    shape = edge_shape(road, s_from, s_to)
    (x0, y0), (x1, y1) = shape[0], shape[-1]
    nodes = ("<nodes>\n"
             f'    <node id="start" x="{x0:.3f}" y="{y0:.3f}" type="priority"/>\n'
             f'    <node id="end" x="{x1:.3f}" y="{y1:.3f}" type="priority"/>\n'
             "</nodes>\n")
    pts = " ".join(f"{x:.3f},{y:.3f}" for x, y in shape)
    edges = ("<edges>\n"
             f'    <edge id="{EDGE}" from="start" to="end" numLanes="{road.lanes}" '
             f'speed="{SPEED_CAP_M_S:g}" width="{road.lane_width_m:g}" spreadType="right" '
             f'shape="{pts}"/>\n'
             "</edges>\n")
    return nodes, edges


def vehicle_types(cars: Sequence[Car], lanes: int) -> str:
    """A routes file with one ``vType`` per car and the one route."""
    out = ["<routes>"]
    for car in {c.name: c for c in cars}.values():
        out.append(
            f"    <vType id={quoteattr(car.name)} vClass=\"passenger\" "
            f'length="{car.length_m:g}" width="{car.width_m:g}" mass="{car.mass_kg:g}" '
            f'accel="{car.accel_max_m_s2:.6g}" decel="{car.brake_max_m_s2:.6g}" '
            f'emergencyDecel="{car.brake_max_m_s2:.6g}" minGap="0" maxSpeed="{SPEED_CAP_M_S:g}" '
            f'speedFactor="1" speedDev="0" carFollowModel="CC" tauEngine="{car.accel_lag_s:g}" '
            f'lanesCount="{lanes}"/>')
    out.append(f'    <route id="{EDGE}" edges="{EDGE}"/>')
    out.append("</routes>")
    return "\n".join(out) + "\n"


def build_network(road: Road, s_from: float, s_to: float, folder: str) -> str:
    """The ``.net.xml`` of the road from ``s_from`` to ``s_to``: netconvert run on
    the plain network in ``folder``, its output kept in picc's cache
    (``<cache>/sumo-nets/``, named by a hash of the plain files) so that a run
    of the same road reuses it."""
    import hashlib

    from picc.paths import cache_root
    exe = netconvert()
    if exe is None:
        raise SumoUnavailable(f"SUMO's netconvert is not installed: {INSTALL_HINT}")
    nodes, edges = plain_network(road, s_from, s_to)
    key = hashlib.sha256((nodes + edges + exe).encode()).hexdigest()[:20]
    cached = cache_root() / "sumo-nets" / f"{key}.net.xml"
    if cached.is_file():
        return str(cached)
    nod, edg = os.path.join(folder, "road.nod.xml"), os.path.join(folder, "road.edg.xml")
    net = os.path.join(folder, "road.net.xml")
    for path, text in ((nod, nodes), (edg, edges)):
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
    proc = subprocess.run([exe, "--node-files", nod, "--edge-files", edg, "--output-file", net,
                           "--offset.disable-normalization", "true", "--no-turnarounds", "true",
                           "--geometry.remove", "false", "--no-warnings", "true"],
                          check=False, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed on the scenario's road: {proc.stderr.strip()}")
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(f".{key}.{os.getpid()}.tmp")
        shutil.copyfile(net, tmp)
        os.replace(tmp, cached)
    except OSError:                     # no writable cache: use this run's copy
        return net
    return str(cached)


# ------------------------------------------------------------------ plant
def _hits(X: Array, pi: NDArray[np.int64], pj: NDArray[np.int64], front: Array, rear: Array,
          width: Array) -> NDArray[np.bool_]:
    """Do the cars of pairs ``(pi[p], pj[p])`` overlap?  The metrics' own
    separating-axis test on their rectangles (numpy; SUMO steps are few)."""
    from picc.sim.metrics import corners, overlap
    C = corners(X[0], X[1], X[3], front, rear, width)
    return overlap(C[pi], C[pj])


class SumoPlant:
    """The plant interface of :class:`picc.sim.plant.Integrator` over libsumo.

    ``X0`` is the initial ``(6, N)`` state (rear-axle positions, speeds,
    headings); ``cars``, ``lanes`` (each vehicle's start lane) and ``speed_cap``
    what SUMO needs to place them."""

    def __init__(self, road: Road, cars: Sequence[Car], lanes: Sequence[int], X0: Array,
                 dt: float, duration_s: float, *, seed: int = 0,
                 lane_change_s: float = 5.0) -> None:
        why = available()
        if why is not None:
            raise SumoUnavailable(why)
        libsumo = _libsumo()
        self.ls = libsumo
        self.road = road
        self.n = n = len(cars)
        self.ids = [f"v{i}" for i in range(n)]
        self.front = np.array([c.front_m for c in cars])
        self.wheelbase = np.array([c.wheelbase_m for c in cars])
        self.lane_w = road.lane_width_m
        s0, _, _, _ = road.frenet(X0[0], X0[1])
        front_s = s0 + self.front
        v_top = max(float(np.max(X0[2])), SPEED_CAP_M_S)
        self.s_from = float(np.min(s0)) - 100.0
        s_to = float(np.max(front_s)) + v_top * duration_s + 200.0
        self._dir: tempfile.TemporaryDirectory[str] | None = \
            tempfile.TemporaryDirectory(prefix="picc-sumo-")
        folder = self._dir.name  # type: ignore[union-attr]
        net = build_network(road, self.s_from, s_to, folder)
        rou = os.path.join(folder, "types.rou.xml")
        with open(rou, "w", encoding="utf-8") as f:
            f.write(vehicle_types(cars, road.lanes))
        if libsumo.simulation.isLoaded():
            libsumo.close()
        libsumo.start(["sumo", "--net-file", net, "--route-files", rou,
                       "--step-length", repr(dt), "--step-method.ballistic", "true",
                       "--lanechange.duration", repr(lane_change_s),
                       "--collision.action", "none", "--seed", str(seed),
                       "--no-step-log", "true", "--no-warnings", "true",
                       "--duration-log.disable", "true"])
        self.started = True
        vx = self.ls.vehicle
        for i, car in enumerate(cars):
            x, y = X0[0, i] + self.front[i] * math.cos(X0[3, i]), \
                X0[1, i] + self.front[i] * math.sin(X0[3, i])
            _, pos, _ = libsumo.simulation.convertRoad(x, y)
            vx.add(self.ids[i], EDGE, typeID=car.name, departPos=repr(pos),
                   departSpeed=repr(float(X0[2, i])), departLane=str(int(lanes[i])))
        libsumo.simulationStep()           # inserts them where they are: SUMO's t = dt is picc's 0
        missing = [self.ids[i] for i in range(n) if self.ids[i] not in vx.getIDList()]
        if missing:
            self.close()
            raise RuntimeError(f"SUMO did not insert vehicles {', '.join(missing)}")
        for vid in self.ids:
            vx.setSpeedMode(vid, 0)
            vx.setLaneChangeMode(vid, 0)
            vx.setParameter(vid, "carFollowModel.ccac", "1")       # not the human driver
            vx.setParameter(vid, "carFollowModel.ccds", repr(SPEED_CAP_M_S))
            vx.setParameter(vid, "carFollowModel.ccfa", "1:0")
        self._a_set = np.zeros(n)
        self._lane = np.array(lanes, dtype=np.int64)
        self.steps = 0
        self.X = self._read()

    # the interface of picc.sim.plant.Integrator
    def advance(self, X: Array, target: Array, dt: float, k: int,
                pairs: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
                shape: tuple[Array, Array, Array] | None = None,
                ) -> tuple[Array, NDArray[np.bool_]]:
        """``k`` SUMO steps with the acceleration commands ``target[1]`` held (the
        steering commands ``target[0]`` have no SUMO counterpart); ``hits[s, p]``:
        did pair ``p`` overlap after step ``s``."""
        vx, ls = self.ls.vehicle, self.ls
        for i in np.flatnonzero(target[1] != self._a_set):
            vx.setParameter(self.ids[i], "carFollowModel.ccfa", f"1:{float(target[1, i])!r}")
        self._a_set = target[1].copy()
        if pairs is None or shape is None:
            pi = pj = np.zeros(0, dtype=np.int64)
            front = rear = width = self.front
        else:
            (pi, pj), (front, rear, width) = pairs, shape
        hits = np.zeros((k, len(pi)), dtype=np.bool_)
        for step in range(k):
            ls.simulationStep()
            if len(pi) or step == k - 1:
                self.X = self._read()
                if len(pi):
                    hits[step] = _hits(self.X, pi, pj, front, rear, width)
        self.steps += k
        return self.X.copy(), hits

    def lane_reference(self, d_ref: Array) -> None:
        """The lateral law's reference (a lane centre per vehicle): a lane change
        where it names another lane than the last one asked for."""
        want = np.clip(np.rint(d_ref / self.lane_w), 0, self.road.lanes - 1).astype(np.int64)
        for i in np.flatnonzero(want != self._lane):
            self.ls.vehicle.changeLane(self.ids[i], int(want[i]), 1e6)
        self._lane = want

    def close(self) -> None:
        if getattr(self, "started", False):
            self.started = False
            if self.ls.simulation.isLoaded():
                self.ls.close()
        d: tempfile.TemporaryDirectory[str] | None = getattr(self, "_dir", None)
        if d is not None:
            d.cleanup()
            self._dir = None

    def _read(self) -> Array:
        """The ``(6, N)`` state: SUMO's front-bumper positions moved back to the
        rear axle; SUMO's angle (degrees clockwise from north) as ψ; no steering angle."""
        vx = self.ls.vehicle
        X = np.empty((6, self.n))
        for i, vid in enumerate(self.ids):
            x, y = vx.getPosition(vid)
            psi = math.radians(90.0 - vx.getAngle(vid))
            X[0, i] = x - self.front[i] * math.cos(psi)
            X[1, i] = y - self.front[i] * math.sin(psi)
            X[2, i] = vx.getSpeed(vid)
            X[3, i] = psi
            X[5, i] = vx.getAcceleration(vid)
        X[4] = np.nan
        return X

    def __del__(self) -> None:
        self.close()


def make(road: Road, cars: Sequence[Car], lanes: Sequence[int], X0: Array, dt: float,
         duration_s: float, seed: int, options: dict[str, Any]) -> SumoPlant:
    """The SUMO plant for a scenario (``options``: the scenario's ``[sumo]`` table)."""
    return SumoPlant(road, cars, lanes, X0, dt, duration_s, seed=seed,
                     lane_change_s=float(options.get("lane_change_s", 5.0)))
