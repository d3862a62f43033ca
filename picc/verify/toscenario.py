"""A scenario for ``picc simulate`` from a counterexample's instance
(``picc replay --scenario OUT.toml``), where physics allows it.

The verifier has no physics, the simulator has nothing else: what carries
over is who is on the road and whom each joiner's join rule picks.  The
layout is the paper's: the vehicle without a leader heads a platoon in lane
0, the other non-joiners follow it in address order with 10 m gaps (14.3 m
rear axle to rear axle), and each joiner starts in lane 1 just ahead of the
follower its join rule picks (the rule takes the non-leader nearest behind
the joiner), at most two beside one follower's gap (the room there is).
The pick is the instance's ``@T``, else the follower the counterexample's
``join_ok`` answered ``True`` for.  Where the instance does not fit this
layout -- several vehicles without a leader, a joiner with no pick, a pick
that is the head or a joiner, three joiners at one follower -- there is no
scenario, and the error says why.
"""

from __future__ import annotations

import os
from typing import Any

from picc.runtime.values import Vid
from picc.verify.instance import Instance

GAP_M = 14.3                 # d_x = 10 m plus a Prius's length, rear axle to rear axle
HEAD_S_M = 200.0
JOINER_OFFSETS_M = (2.1, 13.1)   # ahead of the picked follower, behind the one before it


class ScenarioError(ValueError):
    """The instance does not fit a road layout; the message says why."""


def _picks(instance: Instance, labels: list[Any]) -> dict[int, int]:
    picks = {v.addr: v.join for v in instance.vehicles if v.join is not None}

    def walk(lab: Any) -> None:
        if isinstance(lab, tuple) and lab:
            if lab[0] == "period":
                for sub in lab[4]:
                    walk(sub)
            elif lab[0] == "answer" and lab[2] in ("join_ok", "check_join") and lab[3] \
                    and isinstance(lab[3][0], Vid) and lab[4] and lab[4][0] is True:
                picks.setdefault(lab[1], lab[3][0].addr)
    for lab in labels:
        walk(lab)
    return picks


def scenario_text(instance: Instance, labels: list[Any], spec: str, out: str,
                  duration_s: float = 40.0) -> str:
    vs = instance.vehicles
    picks = _picks(instance, labels)
    joiners = [v for v in vs if v.role == "Joiner" or v.addr in picks]
    heads = [v for v in vs if v not in joiners and v.leader is None]
    if len(heads) != 1:
        raise ScenarioError(f"a platoon needs one vehicle without a leader to head it; the "
                            f"instance has {len(heads)} ({', '.join(v.role for v in heads)})")
    platoon = [heads[0]] + [v for v in vs if v not in joiners and v is not heads[0]]
    name: dict[int, str] = {platoon[0].addr: "L"}
    for k, v in enumerate(platoon[1:], 1):
        name[v.addr] = f"F{k}"
    for k, v in enumerate(joiners, 1):
        name[v.addr] = f"J{k}"
    s_of = {v.addr: HEAD_S_M - k * GAP_M for k, v in enumerate(platoon)}
    beside: dict[int, list[int]] = {}
    for j in joiners:
        t = picks.get(j.addr)
        if t is None:
            raise ScenarioError(f"joiner {name[j.addr]} (vehicle {j.addr}) has no join pick: "
                                "give it one in the instance (Joiner@T)")
        if t not in s_of or t == platoon[0].addr:
            raise ScenarioError(f"joiner {name[j.addr]}'s pick, vehicle {t}, is not a follower "
                                "of the platoon (the join rule never picks a leader)")
        beside.setdefault(t, []).append(j.addr)
    for t, js in beside.items():
        if len(js) > len(JOINER_OFFSETS_M):
            raise ScenarioError(f"{len(js)} joiners pick {name[t]}: at most "
                                f"{len(JOINER_OFFSETS_M)} fit beside its gap")
        for k, ja in enumerate(js):
            s_of[ja] = s_of[t] + JOINER_OFFSETS_M[k]
    rel = os.path.relpath(os.path.abspath(spec), os.path.dirname(os.path.abspath(out)))
    lines = [
        "# Written by picc replay --scenario from a counterexample of the verifier",
        f"# (instance {instance.describe()}): its vehicles, and each joiner placed",
        "# just ahead of the follower its join rule picks.",
        "",
        "[scenario]",
        f'name = "{os.path.splitext(os.path.basename(out))[0]}"',
        f'spec = "{rel}"',
        f"duration_s = {duration_s}",
        "seed = 1",
        "",
        "[road]", "lanes = 2", "lane_width_m = 3.5", "",
        "[radio]", "range_m = 300.0", "beacon_period_s = 0.01", "",
        "[safety]", "floor_m = 2.0", "",
        "[defaults]", 'car = "prius"', "speed_m_s = 25.0",
        'laws = { g_x = "cruise", f_x = "pid", g_y = "lane", f_y = "lane" }',
    ]
    ahead: dict[int, str] = {}
    for k, v in enumerate(platoon[1:], 1):
        ahead[v.addr] = name[platoon[k - 1].addr]
    for v in vs:
        lines += ["", "[[vehicles]]", f'name = "{name[v.addr]}"', f'role = "{v.role}"']
        if v.addr in ahead:
            lines.append(f'leader = "{ahead[v.addr]}"')
        lines += [f"lane = {1 if v in joiners else 0}", f"s_m = {s_of[v.addr]:.1f}"]
    return "\n".join(lines) + "\n"
