"""The road: a multi-lane highway along a reference line of straight and
constant-curvature sections, with Frenet coordinates (s along, d to the left).

The reference line starts at the origin heading along +x; before its first
section and after its last it continues straight, so every point projects.
Lane ``k`` (0 = the rightmost) has its centre at ``d = k · lane_width``.  On
the default straight road ``s = x`` and ``d = y``.

"Driving forward with respect to the road geometry" (g_x, g_y) reads the road
heading and curvature at the vehicle's ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Section:
    """A piece of the reference line: ``length_m`` long with curvature ``curvature_1_m``
    (1/m, positive to the left; 0 for straight)."""

    length_m: float
    curvature_1_m: float = 0.0


@dataclass(frozen=True)
class Road:
    """A highway: ``lanes`` lanes of ``lane_width_m`` along ``sections``."""

    lanes: int = 2
    lane_width_m: float = 3.5
    sections: tuple[Section, ...] = ()
    _starts: tuple[tuple[float, float, float, float], ...] = field(init=False, repr=False)
    _straight: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        starts = []
        x = y = th = s = 0.0
        for sec in self.sections:
            starts.append((x, y, th, s))
            L, k = sec.length_m, sec.curvature_1_m
            if k == 0.0:
                x, y = x + L * np.cos(th), y + L * np.sin(th)
            else:
                x += (np.sin(th + k * L) - np.sin(th)) / k
                y += (np.cos(th) - np.cos(th + k * L)) / k
                th += k * L
            s += L
        starts.append((x, y, th, s))          # the straight continuation
        object.__setattr__(self, "_starts", tuple(starts))
        object.__setattr__(self, "_straight", all(
            sec.curvature_1_m == 0.0 for sec in self.sections) and all(
            st[2] == 0.0 for st in self._starts))

    @property
    def straight(self) -> bool:
        return self._straight

    def lane_centre(self, lane: int | NDArray[Any]) -> Any:
        """The ``d`` of a lane's centre [m]."""
        return lane * self.lane_width_m

    def lane_of(self, d: Array) -> NDArray[np.int64]:
        """The lane a lateral offset lies in (clipped to the road)."""
        return np.clip(np.rint(d / self.lane_width_m), 0, self.lanes - 1).astype(np.int64)

    # ------------------------------------------------------------ projections
    def frenet(self, x: Array, y: Array) -> tuple[Array, Array, Array, Array]:
        """(s, d, road heading, road curvature) at each point."""
        if self._straight:
            n = len(x)
            return x.copy(), y.copy(), np.zeros(n), np.zeros(n)
        n = len(x)
        best_s = np.zeros(n)
        best_d = np.full(n, np.inf)
        best_th = np.zeros(n)
        best_k = np.zeros(n)
        pieces = [(st, sec.length_m, sec.curvature_1_m)
                  for st, sec in zip(self._starts, self.sections)]
        pieces.append((self._starts[-1], np.inf, 0.0))
        x0, y0, th0, _ = self._starts[0]
        pieces.insert(0, ((x0, y0, th0, 0.0), -np.inf, 0.0))   # backwards continuation
        for (px, py, pth, ps), L, k in pieces:
            dx, dy = x - px, y - py
            if k == 0.0:
                t = dx * np.cos(pth) + dy * np.sin(pth)
                d = -dx * np.sin(pth) + dy * np.cos(pth)
                th = np.full(n, pth)
                ok = (t >= 0) & (t <= L) if L >= 0 else (t <= 0)
            else:
                r = 1.0 / k
                cx, cy = px - r * np.sin(pth), py + r * np.cos(pth)
                wx, wy = x - cx, y - cy
                a0 = np.arctan2(py - cy, px - cx)
                a = np.arctan2(wy, wx)
                da = np.mod((a - a0) * np.sign(k) + np.pi, 2 * np.pi) - np.pi
                t = da / abs(k)
                d = np.sign(k) * (abs(r) - np.hypot(wx, wy))
                th = pth + k * t
                ok = (t >= 0) & (t <= L)
            better = ok & (np.abs(d) < np.abs(best_d))
            best_s = np.where(better, ps + t, best_s)
            best_d = np.where(better, d, best_d)
            best_th = np.where(better, th, best_th)
            best_k = np.where(better, k, best_k)
        return best_s, best_d, best_th, best_k

    def cartesian(self, s: float, d: float) -> tuple[float, float, float]:
        """(x, y, heading) of the point ``d`` to the left of the reference line at ``s``."""
        idx = len(self.sections)
        for i, (_, _, _, s0) in enumerate(self._starts[:-1]):
            if s < s0 + self.sections[i].length_m:
                idx = i
                break
        if s < 0.0:
            idx = -1
        if idx == -1:
            px, py, pth, ps = self._starts[0]
            k = 0.0
        else:
            px, py, pth, ps = self._starts[idx]
            k = self.sections[idx].curvature_1_m if idx < len(self.sections) else 0.0
        t = s - (0.0 if idx == -1 else ps)
        if k == 0.0:
            cx, cy, th = px + t * np.cos(pth), py + t * np.sin(pth), pth
        else:
            th = pth + k * t
            cx = px + (np.sin(th) - np.sin(pth)) / k
            cy = py + (np.cos(pth) - np.cos(th)) / k
        return float(cx - d * np.sin(th)), float(cy + d * np.cos(th)), float(th)
