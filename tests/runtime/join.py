"""Scripted platoon scenarios over the in-memory transport (used by the join
tests and the benchmark).

The low level is scripted: each vehicle has its own StaticObservations, set
on cue so that an automaton's guard holds once the vehicle is in the mode
that waits for it; services are answered from a table (a joiner says True for
its chosen follower only).
"""

from __future__ import annotations

from picc.runtime import Event, MemoryTransport, StaticObservations, StepOutput, Vehicle, Vid
from picc.runtime.ir import ProgramTable

PERIOD = 0.1


class Scenario:
    """Vehicles by address, with roles, initial leaders and joiners' choices."""

    def __init__(self, program: ProgramTable, vehicles: list[tuple[int, str, int | None]],
                 choices: dict[int, int], *, trace: bool = True, instant: bool = False) -> None:
        self.net = MemoryTransport()
        self.vehicles = [Vehicle(program, addr, role, self.net.endpoint(addr),
                                 leader=None if ldr is None else Vid(ldr), trace=trace)
                         for addr, role, ldr in vehicles]
        self.by_addr = {v.address: v for v in self.vehicles}
        self.choices = choices
        # far from the place to join until the script says otherwise
        start = 10.0 if instant else 30.0
        self.obs = {v.address: StaticObservations({"dist_x": start, "dist_y": 0.0 if instant
                                                   else 3.5}) for v in self.vehicles}
        self.outputs: list[dict[int, StepOutput]] = []
        self.k = 0

    def cue(self) -> None:
        """The low level's part: the car reaches the gap once its automaton aims for it."""
        for v in self.vehicles:
            o = self.obs[v.address]
            if v.mode in ("InitiateJoin", "MakeSpace"):
                o.set("dist_x", value=10.1)
            elif v.mode == "Merge":
                o.set("dist_y", value=0.05)

    def step(self) -> dict[int, StepOutput]:
        self.k += 1
        self.cue()
        row = {}
        for v in self.vehicles:
            out = v.step(self.k * PERIOD, self.obs[v.address])
            row[v.address] = out
            for r in out.requests:
                assert r.name == "join_ok"
                chosen = self.choices.get(v.address)
                v.answer(r.token, (chosen is not None and r.args[0] == Vid(chosen),))
        self.outputs.append(row)
        return row

    def run(self, periods: int) -> None:
        for _ in range(periods):
            self.step()

    def events(self, *kinds: str) -> list[Event]:
        return [e for row in self.outputs for o in row.values() for e in o.events
                if not kinds or e.kind in kinds]

    def messages(self) -> list[Event]:
        """The π-level messages between vehicles: broadcasts and offers, in order."""
        return [e for e in self.events("bcast", "send") if e.kind == "bcast"
                or e.peer != e.vehicle]
