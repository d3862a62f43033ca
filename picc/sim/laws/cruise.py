"""g_x: cruise along the road at a reference speed, Plexe's cruise law
(``docs/sources.md``, "Longitudinal controllers"): u = clamp(k_p (v_ref − v), ±1.5 m/s²),
k_p = 1; while the reference profile changes, its own acceleration is the
command, so that a braking profile of 8 m/s² brakes at 8 m/s².

A car cruising does not drive into the one ahead of it: when the forward
range sensor sees a vehicle, the command is at most Plexe's ACC law
(Rajamani eq. 6.18) u = −(1/T)[(v − v_p) + λ(−g + T v + 2)], λ = 0.1, with
a short time headway T = 0.3 s — a backstop that leaves a car cruising
10 m behind another at 25 m/s alone and brakes it when it closes in.

Each vehicle's reference speed is a :class:`Profile`: constant, ``brake``
(from ``t0_s`` at ``decel_m_s2`` down to ``to_m_s``) or ``sine`` (amplitude
``amp_m_s`` at ``freq_hz`` from ``t0_s``: Plexe's ±10 km/h at 0.2 Hz).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from picc.sim import kernel
from picc.sim.laws.base import Array, Index, LongInputs

K_P = 1.0            # [1/s]
CLAMP = 1.5          # [m/s²]
ACC_T_S = 0.3        # [s]
ACC_LAMBDA = 0.1


@dataclass(frozen=True, slots=True)
class Profile:
    """A reference-speed profile [m/s] over time [s]."""

    speed_m_s: float
    kind: str = "constant"          # constant | brake | sine
    t0_s: float = 0.0
    decel_m_s2: float = 8.0
    to_m_s: float = 0.0
    amp_m_s: float = 10.0 / 3.6
    freq_hz: float = 0.2

    def at(self, t: float) -> tuple[float, float]:
        """(v_ref [m/s], a_ref [m/s²]) at time ``t``."""
        if self.kind == "brake" and t >= self.t0_s:
            v = self.speed_m_s - self.decel_m_s2 * (t - self.t0_s)
            return (v, -self.decel_m_s2) if v > self.to_m_s else (self.to_m_s, 0.0)
        if self.kind == "sine" and t >= self.t0_s:
            w = 2 * np.pi * self.freq_hz
            ph = w * (t - self.t0_s)
            return (self.speed_m_s + self.amp_m_s * float(np.sin(ph)),
                    self.amp_m_s * w * float(np.cos(ph)))
        return self.speed_m_s, 0.0


class Cruise:
    """Cruise control over the vehicles ``idx``, each with its own profile."""

    name = "cruise"
    serves = ("g_x",)

    def __init__(self, idx: Index, profiles: Sequence[Profile]) -> None:
        self.idx = idx
        self.profiles = list(profiles)
        codes = {"constant": 0, "brake": 1, "sine": 2}
        self.kinds = np.array([codes.get(p.kind, 0) for p in self.profiles], dtype=np.int64)
        self.table = np.array([[p.speed_m_s, p.t0_s, p.decel_m_s2, p.to_m_s, p.amp_m_s,
                                p.freq_hz] for p in self.profiles], dtype=np.float64
                              ).reshape(len(self.profiles), 6)
        # the law's constants as the compiled loop glue reads them
        # (picc.sim.kernel.longitudinal): k_p, clamp, and the backstop's T, λ
        self.consts = np.array([K_P, CLAMP, ACC_T_S, ACC_LAMBDA])

    def compute(self, inp: LongInputs) -> Array:
        # while a profile brakes or accelerates, its own acceleration is the
        # command (Plexe's braking manoeuvre: the leader decelerates at 8 m/s²);
        # the law itself is compiled: picc.sim.kernel.cruise
        n = len(inp.v)
        g = inp.ahead_gap if inp.ahead_gap is not None else np.full(n, np.nan)
        va = inp.ahead_v if inp.ahead_v is not None else np.full(n, np.nan)
        return kernel.cruise(self.idx, inp.t, inp.v, g, va, self.kinds, self.table, K_P,
                             CLAMP, ACC_T_S, ACC_LAMBDA)
