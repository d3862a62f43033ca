"""g_y (keep the own lane) and f_y (reach and keep a vehicle's lane): one
lateral law with two ways of choosing the lane, vectorised.

    ḋ_des = clip(−k_d (d − d_ref), ±v_lat,max)         desired lateral speed
    ψ_des − ψ_road = asin(ḋ_des / v)                     heading that gives it
    r = v κ_road + k_ψ (ψ_des − ψ)                       yaw rate
    δ = atan(l_wb r / v)                                 KS model: ψ̇ = v tan δ / l_wb

k_d = 0.6 1/s, k_ψ = 2.5 1/s, v_lat,max = 1.0 m/s: a 3.5 m lane change takes
about five seconds, smooth at highway speed.
"""

from __future__ import annotations

import numpy as np

from picc.sim import kernel
from picc.sim.laws.base import Array, Index, LatInputs

K_D = 0.6
K_PSI = 2.5
V_LAT_MAX = 1.0
V_MIN = 1.0


class LaneFollow:
    """Lateral control of the vehicles ``idx`` towards each one's ``d_ref``."""

    name = "lane"
    serves = ("g_y", "f_y", "h_y")

    def __init__(self, idx: Index) -> None:
        self.idx = idx
        # the constants in the order picc.sim.kernel.lane takes them (the
        # compiled loop glue, picc.sim.kernel.actuate, passes this array)
        self.consts = np.array([K_D, K_PSI, V_LAT_MAX, V_MIN])

    def compute(self, inp: LatInputs) -> Array:
        return kernel.lane(self.idx, inp.v, inp.d, inp.d_ref, inp.heading_err, inp.road_curv,
                           inp.wheelbase, K_D, K_PSI, V_LAT_MAX, V_MIN)
