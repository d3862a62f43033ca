"""The plant: CommonRoad's kinematic single-track (KS) model, rear-axle reference.

State, one column per vehicle, rows (``docs/sources.md``,
"Kinematic bicycle model")::

    X[0] x [m]   X[1] y [m]   X[2] v [m/s]   X[3] ψ heading [rad]
    X[4] δ steering angle [rad]              X[5] a actual acceleration [m/s²]

(CommonRoad's ``[x, y, δ, v, ψ]`` reordered so that the two actuator states
are one contiguous slice: the step costs about 60 numpy operations whatever
the number of vehicles — see ``docs/simulator.md``, "Performance".)

    ẋ = v cos ψ    ẏ = v sin ψ    δ̇ = v_δ    v̇ = a    ψ̇ = (v / l_wb) tan δ
    ȧ = (a_cmd − a) / τ_a                              (first-order actuator lag)
    v_δ = clip((δ_cmd − δ) / τ_δ, ±v_δ,max)            (steering servo, rate-limited)

Commands are clipped to the car's limits first (``a_cmd`` to
[−brake_max, accel_max], ``δ_cmd`` to ±δ_max) and held over a step.  A car does
not reverse: the speed is clamped at 0 after each step and, standing still, the
actuator cannot hold a braking acceleration.  Everything here is a pure
function over numpy arrays — the reference; the loop owns time and calls
:meth:`Integrator.advance`, the same steps compiled (:mod:`picc.sim.kernel`,
checked against :meth:`Integrator.step` in ``tests/sim/test_plant.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from picc.sim.cars import Car

Array = NDArray[np.float64]
N_STATE = 6
X_, Y_, V, PSI, DELTA, A = range(N_STATE)


@dataclass(frozen=True)
class PlantParams:
    """The cars' figures as arrays, one entry per vehicle."""

    wheelbase_m: Array
    accel_max: Array
    brake_max: Array
    steer_max: Array
    steer_rate_max: Array
    accel_lag_s: Array
    steer_lag_s: Array

    @staticmethod
    def of(cars: Sequence[Car]) -> PlantParams:
        def col(attr: str) -> Array:
            return np.array([getattr(c, attr) for c in cars], dtype=np.float64)
        return PlantParams(col("wheelbase_m"), col("accel_max_m_s2"), col("brake_max_m_s2"),
                           col("steer_max_rad"), col("steer_rate_max_rad_s"),
                           col("accel_lag_s"), col("steer_lag_s"))

    @property
    def inv_lag(self) -> Array:
        """(2, N): 1/τ_δ and 1/τ_a."""
        return np.vstack([1.0 / self.steer_lag_s, 1.0 / self.accel_lag_s])

    @property
    def rate_bounds(self) -> tuple[Array, Array]:
        """(2, N) lower and upper bounds on [δ̇, ȧ] (ȧ is not limited)."""
        inf = np.full_like(self.steer_rate_max, np.inf)
        return (np.vstack([-self.steer_rate_max, -inf]), np.vstack([self.steer_rate_max, inf]))


def initial_state(x: Array, y: Array, v: Array, psi: Array) -> Array:
    """A (6, N) state with steering and acceleration at rest."""
    n = len(x)
    X = np.zeros((N_STATE, n))
    X[X_], X[Y_], X[V], X[PSI] = x, y, v, psi
    return X


def saturate(a_cmd: Array, steer_cmd: Array,
             P: PlantParams) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Commands clipped to the limits, and which vehicles hit a longitudinal limit."""
    a = np.clip(a_cmd, -P.brake_max, P.accel_max)
    d = np.clip(steer_cmd, -P.steer_max, P.steer_max)
    return a, d, (a != a_cmd)


class Integrator:
    """RK4 over all vehicles with the parameters' derived arrays computed once.

    Pure in effect: :meth:`step` returns a new state and keeps no state of its
    own between calls beyond scratch buffers.
    """

    def __init__(self, P: PlantParams) -> None:
        self.P = P
        self.inv_wb = 1.0 / P.wheelbase_m
        self.inv_lag = P.inv_lag
        self.lo, self.hi = P.rate_bounds
        self.rate = np.ascontiguousarray(P.steer_rate_max, dtype=np.float64)
        self.inv_lag = np.ascontiguousarray(self.inv_lag)
        self._no_pairs = np.zeros(0, dtype=np.int64)

    def derivative(self, X: Array, target: Array) -> Array:
        """Ẋ, with ``target`` (2, N) the saturated [δ_cmd, a_cmd] held over the step."""
        dX = np.empty_like(X)
        v = np.maximum(X[V], 0.0)         # a stage may dip below 0 at standstill
        psi = X[PSI]
        np.multiply(v, np.cos(psi), out=dX[X_])
        np.multiply(v, np.sin(psi), out=dX[Y_])
        dX[V] = X[A]
        np.multiply(v * self.inv_wb, np.tan(X[DELTA]), out=dX[PSI])
        r = np.subtract(target, X[4:6])
        r *= self.inv_lag
        np.minimum(r, self.hi, out=r)
        np.maximum(r, self.lo, out=dX[4:6])
        return dX

    def step(self, X: Array, a_t: Array, d_t: Array, dt: float, *,
             target: Array | None = None, slow: bool = True) -> Array:
        """One classical Runge–Kutta step of ``dt`` [s] with saturated commands held.

        ``target`` may pass ``[d_t, a_t]`` already stacked; ``slow=False``
        promises that no vehicle can reach standstill within the step (the loop
        knows: every speed is above what one step of full braking removes), which
        skips the standstill clamp.
        """
        if target is None:
            target = np.empty((2, X.shape[1]))
            target[0] = d_t
            target[1] = a_t
        h = 0.5 * dt
        k1 = self.derivative(X, target)
        k2 = self.derivative(X + h * k1, target)
        k3 = self.derivative(X + h * k2, target)
        k4 = self.derivative(X + dt * k3, target)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= dt / 6.0
        out = X + k2
        if not slow:
            return out
        # no reversing: at standstill the speed is 0 and braking holds no acceleration
        moving = out[V] > 0.0
        np.maximum(out[V], 0.0, out=out[V])
        np.maximum(out[A], np.where(moving, -np.inf, 0.0), out=out[A])
        return out


    def lane_reference(self, d_ref: Array) -> None:
        """The lateral law's lane reference: the bicycle model steers to it through
        the steering command instead, so there is nothing to do."""

    def close(self) -> None:
        """Nothing to release."""

    def advance(self, X: Array, target: Array, dt: float, k: int,
                pairs: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
                shape: tuple[Array, Array, Array] | None = None,
                ) -> tuple[Array, NDArray[np.bool_]]:
        """``k`` steps of :meth:`step` (standstill clamp after each) in one call of
        the compiled kernel (:func:`picc.sim.kernel.advance`); with ``pairs``
        (indices ``pi``, ``pj``) and ``shape`` (front, rear, width [m]) it also
        returns, per step, whether each pair's rectangles overlap after it."""
        from picc.sim.kernel import advance
        if pairs is None or shape is None:
            pi = pj = self._no_pairs
            z = self.rate
            front = rear = width = z
        else:
            (pi, pj), (front, rear, width) = pairs, shape
        out = np.empty((6, X.shape[1]))
        hits = np.empty((k, len(pi)), dtype=np.bool_)
        advance(np.ascontiguousarray(X), np.ascontiguousarray(target), self.inv_wb,
                self.inv_lag, self.rate, dt, k, pi, pj, front, rear, width, out, hits)
        return out, hits


class Plant(Protocol):
    """What the loop drives: :class:`Integrator` (the bundled model) or
    :class:`picc.sim.sumo.SumoPlant` (``[scenario] plant = "sumo"``)."""

    def advance(self, X: Array, target: Array, dt: float, k: int,
                pairs: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
                shape: tuple[Array, Array, Array] | None = None,
                ) -> tuple[Array, NDArray[np.bool_]]: ...

    def lane_reference(self, d_ref: Array) -> None: ...

    def close(self) -> None: ...


def make(sc: Any, P: PlantParams, X0: Array, seed: int, duration_s: float) -> Plant:
    """The plant the scenario ``sc`` names, starting from the state ``X0``, for a
    run of ``duration_s`` with ``seed``."""
    if sc.plant == "sumo":
        from picc.sim import sumo
        return sumo.make(sc.road, [v.car for v in sc.vehicles], [v.lane for v in sc.vehicles],
                         X0, sc.plant_dt_s, duration_s, seed, sc.sumo)
    return Integrator(P)


def rk4_step(X: Array, a_t: Array, d_t: Array, P: PlantParams, dt: float) -> Array:
    """One RK4 step of ``dt`` [s] (convenience over :class:`Integrator`)."""
    return Integrator(P).step(X, a_t, d_t, dt)


def integrate(X: Array, a_t: Array, d_t: Array, P: PlantParams, dt: float,
              steps: int) -> Array:
    """``steps`` RK4 steps of ``dt`` with the commands held (for tests and references)."""
    integ = Integrator(P)
    for _ in range(steps):
        X = integ.step(X, a_t, d_t, dt)
    return X
