"""The join decision: the ``join_ok`` (the paper's ``check_join``) service,
answered by the low-level layer from what the vehicle senses.

The rule (``docs/semantics.md``, "The join decision"; in full in
``docs/simulator.md``):

1. At a joiner's **first** request, it picks its place: among the vehicles it
   has beacons from (within radio range), in its **target lane**, whose
   reference point is **behind** its own (s_j ≤ s_joiner) and which are
   **not leaders** (the beacon's leader flag), the one **nearest** behind it
   (largest s_j; ties by lower address).  That vehicle is the one the joiner
   will merge in front of; its leader becomes the joiner's.
2. ``join_ok(id)`` answers ``True`` exactly when ``id`` is the picked vehicle,
   for this and every later request: at most one ``True`` per joiner.
3. If no vehicle qualifies, every request is answered ``False`` and the join
   cannot happen (reported as aborted).

The target lane is the joiner's ``target_lane`` from the scenario (by default
the lane next to it towards the lane of the nearest leader).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from picc.runtime.values import Value, Vid
from picc.sim.sensors import Sensing

if TYPE_CHECKING:
    from picc.sim.scenario import VehicleSpec


def target_lanes(vs: Sequence[VehicleSpec]) -> dict[int, int]:
    """Each joiner's target lane: its ``target_lane``, else the lane of the
    nearest leader of its group, else the lane to its right."""
    out: dict[int, int] = {}
    for i, v in enumerate(vs):
        if v.role != "Joiner":
            continue
        tl = v.target_lane
        if tl is None:
            leaders = [j for j, w in enumerate(vs) if w.role == "Leader" and w.group == v.group]
            if leaders:
                tl = vs[min(leaders, key=lambda j: abs(vs[j].s_m - v.s_m))].lane
            else:
                tl = max(v.lane - 1, 0)
        out[i] = tl
    return out


@dataclass
class JoinRule:
    """The join decisions of all joiners, made once each."""

    sensing: Sensing
    target_lane: dict[int, int]                   # joiner index -> lane
    choice: dict[int, int | None] = field(default_factory=dict)   # joiner -> picked index
    asked: dict[int, list[tuple[float, int, bool]]] = field(default_factory=dict)

    def pick(self, i: int) -> int | None:
        """The vehicle joiner ``i`` merges in front of (rule 1), or None."""
        sen = self.sensing
        lane = self.target_lane.get(i)
        if lane is None:
            return None
        known = np.isfinite(sen.b_t)
        s_now = np.where(known, sen.b_s + sen.b_v * (sen.t - sen.b_t), -np.inf)
        heard = known & (np.abs(sen.b_s - sen.s[i]) <= sen.radio)
        lanes = sen.road.lane_of(np.where(known, sen.b_d, -1e9))
        ok = heard & (sen.groups == sen.groups[i]) & (lanes == lane) & ~sen.b_leader \
            & (s_now <= sen.s[i])
        ok[i] = False
        if not ok.any():
            return None
        cand = np.flatnonzero(ok)
        return int(cand[np.argmax(s_now[cand])])     # nearest behind; ties: the first

    def answer(self, i: int, now: float, args: tuple[Value, ...]) -> tuple[Value, ...]:
        """The answer to joiner ``i``'s ``join_ok(id)``: ``(True,)`` or ``(False,)``."""
        if i not in self.choice:
            self.choice[i] = self.pick(i)
        picked = self.choice[i]
        vid = args[0] if args else None
        j = self.sensing.lookup(i, vid) if isinstance(vid, Vid) else -1
        ok = picked is not None and j == picked
        self.asked.setdefault(i, []).append((now, j, ok))
        return (ok,)
