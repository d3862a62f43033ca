"""What every law reads, as arrays over the vehicles it drives.

A longitudinal law turns :class:`LongInputs` into a commanded acceleration
[m/s²]; a lateral law turns :class:`LatInputs` into a commanded steering angle
[rad].  Laws are vectorised: one call computes every vehicle bound to the law.
Inputs come from the vehicle's sensors (:mod:`picc.sim.sensors`), never from
the plant's true state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Index = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class LongInputs:
    """Longitudinal inputs for all vehicles (NaN where a vehicle has no target)."""

    t: float                  # simulated time [s]
    v: Array                  # own speed [m/s]
    a: Array                  # own actual acceleration [m/s²]
    gap: Array                # dist_x to the law's target vehicle [m]
    v_target: Array           # the target's speed [m/s]
    a_target: Array           # the target's acceleration [m/s²]
    d_x: Array                # the automaton's parameter d_x [m]
    ahead_gap: Array | None = None   # forward range sensor: gap to the vehicle ahead [m]
    ahead_v: Array | None = None     # that vehicle's speed (range rate + own speed) [m/s]


@dataclass(frozen=True, slots=True)
class LatInputs:
    """Lateral inputs for all vehicles."""

    v: Array                  # own speed [m/s]
    d: Array                  # own lateral offset from the reference line [m]
    heading_err: Array        # own heading minus the road's [rad]
    road_curv: Array          # road curvature at the vehicle [1/m]
    d_ref: Array              # lateral offset of the lane to keep or reach [m]
    wheelbase: Array          # [m]
