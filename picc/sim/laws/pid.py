"""f_x by a tuned PID on the gap error, vectorised over its vehicles.

    e = dist_x(L) − d_x      ė = v_L − v  (measured relative speed)
    u = a_L + clip(k_p e + k_i ∫e + k_d ė, comfort band)
    (a_L: the target's beaconed controller acceleration, as in Plexe's CACC beacons)

Tuning (``docs/simulator.md``, "Laws"): with the first-order actuator lag
τ = 0.5 s the loop is τs³ + s² + k_d s + k_p; k_p = 0.2, k_d = 0.8 put its
poles at −0.44 and −0.78 ± 0.55j, a dominant real pole, so the gap settles on
d_x without overshooting into the safety floor.  The integral (k_i = 0.01)
acts only within ±1 m of d_x and is clamped (anti-windup).  The feedback is
limited to the comfort band [−3.5, 2] m/s² unless the time to collision with
the target falls under 3 s or the gap under half of d_x, when the full
braking of the car is allowed (the plant clips at its own limits); the
feed-forward is not limited, so a follower brakes as hard as its target does.
"""

from __future__ import annotations

import numpy as np

from picc.sim import kernel
from picc.sim.laws.base import Array, Index, LongInputs

K_P, K_I, K_D = 0.2, 0.01, 0.8
I_BAND_M = 1.0
I_MAX = 20.0                        # [m·s]
COMFORT = (-3.5, 2.0)               # [m/s²]
TTC_EMERGENCY_S = 3.0


class PID:
    """Gap keeping by PID for the vehicles ``idx``; keeps one integrator each."""

    name = "pid"
    serves = ("f_x",)

    def __init__(self, idx: Index, dt: float) -> None:
        self.idx = idx
        self.dt = dt
        self.integral = np.zeros(len(idx))
        # the law's constants in the order picc.sim.kernel.pid takes them (the
        # compiled loop glue, picc.sim.kernel.longitudinal, passes this array)
        self.consts = np.array([dt, K_P, K_I, K_D, I_BAND_M, I_MAX, COMFORT[0], COMFORT[1],
                                TTC_EMERGENCY_S])

    def reset(self, which: Array) -> None:
        """Forget the integral of vehicles (by position in ``idx``) whose target changed."""
        self.integral[which.astype(bool)] = 0.0

    def compute(self, inp: LongInputs) -> Array:
        return kernel.pid(self.idx, inp.gap, inp.d_x, inp.v_target, inp.v, inp.a_target,
                          self.integral, self.dt, K_P, K_I, K_D, I_BAND_M, I_MAX,
                          COMFORT[0], COMFORT[1], TTC_EMERGENCY_S)
