"""A scripted join (leader 1, follower 2, joiner 3) over any Endpoint factory,
recording every π message each endpoint was handed and delivered."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path

from picc.diagnostics import Diagnostics
from picc.driver import check_file
from picc.lower import lower
from picc.runtime import StaticObservations, Vehicle, Vid
from picc.runtime.ir import ProgramTable
from picc.runtime.transport import Endpoint, Message

SPEC = str(Path(__file__).resolve().parents[2] / "examples" / "platoon" / "platoon.pi")


@cache
def platoon() -> ProgramTable:
    checked = check_file(SPEC)
    assert checked.ok, [d.message for d in checked.diags]
    diags = Diagnostics()
    program = lower(checked.program, diags)
    assert program is not None, [d.message for d in diags]
    return program


class Recording:
    """Wraps an Endpoint, recording what goes in and comes out."""

    def __init__(self, inner: Endpoint) -> None:
        self.inner = inner
        self.address = inner.address
        self.sent: list[Message] = []
        self.delivered: list[Message] = []
        self.gave_up: list[Message] = []

    def send(self, message: Message, now: float) -> None:
        self.sent.append(message)
        self.inner.send(message, now)

    def poll(self, now: float) -> Sequence[Message]:
        got = self.inner.poll(now)
        self.delivered.extend(got)
        return got

    def failed(self) -> Sequence[Message]:
        got = self.inner.failed()
        self.gave_up.extend(got)
        return got  # type: ignore[return-value]


class Join:
    """Leader 1, follower 2 (leader 1), joiner 3 choosing follower 2."""

    def __init__(self, endpoint: Callable[[int], Endpoint],
                 advance: Callable[[float], None] = lambda t: None,
                 period: float = 0.05, vehicle: Callable[..., Vehicle] | None = None) -> None:
        program = platoon()
        self.period = period
        self.advance = advance
        self.eps = {a: Recording(endpoint(a)) for a in (1, 2, 3)}
        make = vehicle or (lambda a, role, ep, **kw: Vehicle(program, a, role, ep, **kw))
        self.vehicles = [
            make(1, "Leader", self.eps[1]),
            make(2, "Follower", self.eps[2], leader=Vid(1)),
            make(3, "Joiner", self.eps[3]),
        ]
        self.obs = {v.address: StaticObservations({"dist_x": 30.0, "dist_y": 3.5})
                    for v in self.vehicles}
        self.k = 0

    @property
    def done(self) -> bool:
        joiner, follower = self.vehicles[2], self.vehicles[1]
        return joiner.role == "Follower" and follower.leader == Vid(3) \
            and follower.mode == "Follow" and joiner.mode == "Follow"

    def step(self) -> None:
        self.k += 1
        now = self.k * self.period
        self.advance(now)
        for v in self.vehicles:
            o = self.obs[v.address]
            if v.mode in ("InitiateJoin", "MakeSpace"):
                o.set("dist_x", value=10.1)
            elif v.mode == "Merge":
                o.set("dist_y", value=0.05)
            out = v.step(now, o)
            for r in out.requests:
                v.answer(r.token, (r.args[0] == Vid(2),))

    def run(self, max_periods: int) -> int:
        """Step until the join is done (and the links are quiet); the periods used."""
        while not self.done and self.k < max_periods:
            self.step()
        for _ in range(20):        # let the last acknowledgements through
            self.step()
        return self.k

    def pair_streams(self) -> dict[tuple[int, int], tuple[list[Message], list[Message]]]:
        """(src, dst) -> (offers/takens src was handed for dst, those dst delivered from src)."""
        out: dict[tuple[int, int], tuple[list[Message], list[Message]]] = {}
        for a, ep in self.eps.items():
            for m in ep.sent:
                if hasattr(m, "dst"):
                    out.setdefault((a, m.dst), ([], []))[0].append(m)  # type: ignore[union-attr]
            for m in ep.delivered:
                if hasattr(m, "dst"):
                    out.setdefault((m.src, a), ([], []))[1].append(m)
        return out
