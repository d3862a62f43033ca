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

    def reset(self, which: Array) -> None:
        """Forget the integral of vehicles (by position in ``idx``) whose target changed."""
        self.integral[which.astype(bool)] = 0.0

    def compute(self, inp: LongInputs) -> Array:
        i = self.idx
        e = inp.gap[i] - inp.d_x[i]
        de = inp.v_target[i] - inp.v[i]
        valid = np.isfinite(e)
        e = np.where(valid, e, 0.0)
        de = np.where(valid, de, 0.0)
        near = np.abs(e) < I_BAND_M
        self.integral = np.where(near, np.clip(self.integral + e * self.dt, -I_MAX, I_MAX),
                                 self.integral)
        ff = np.where(valid & np.isfinite(inp.a_target[i]), inp.a_target[i], 0.0)
        fb = K_P * e + K_I * self.integral + K_D * de
        closing = np.maximum(-de, 1e-6)
        ttc = np.where(de < 0, inp.gap[i] / closing, np.inf)
        emergency = valid & ((ttc < TTC_EMERGENCY_S) | (inp.gap[i] < 0.5 * inp.d_x[i]))
        lo = np.where(emergency, -np.inf, COMFORT[0])
        return np.where(valid, ff + np.clip(fb, lo, COMFORT[1]), 0.0)
