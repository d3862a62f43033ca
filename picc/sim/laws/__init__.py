"""The laws the automata name, as a library a scenario binds per vehicle.

:data:`LAWS` maps a law's scenario name to its class; each class says which of
the automata's laws (``g_x``, ``f_x``, ``g_y``, ``f_y``) it can drive:

| name | class | drives |
|---|---|---|
| ``cruise`` | :class:`~picc.sim.laws.cruise.Cruise` | g_x |
| ``pid`` | :class:`~picc.sim.laws.pid.PID` | f_x |
| ``mpc`` | :class:`~picc.sim.laws.mpc.MPC` | f_x |
| ``lane`` | :class:`~picc.sim.laws.lateral.LaneFollow` | g_y, f_y |
"""

from __future__ import annotations

from typing import Any

from picc.sim.laws.cruise import Cruise
from picc.sim.laws.lateral import LaneFollow
from picc.sim.laws.mpc import MPC
from picc.sim.laws.pid import PID

LAWS: dict[str, Any] = {"cruise": Cruise, "pid": PID, "mpc": MPC, "lane": LaneFollow}
