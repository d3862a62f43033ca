"""Idle vehicles (Vehicle.idle_commands, Vehicle.skip): a vehicle found idle
does in each later period, while nothing arrives, what its last period did;
skipping those periods leaves it as stepping them would."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import pytest

from picc.runtime import StaticObservations, Vehicle
from picc.runtime.ir import ProgramTable
from picc.runtime.transport import Message, Offer, Taken, Withdraw

from .lowered import lowered_platoon

SPECS = Path(__file__).resolve().parent / "specs"
ROBUST = Path(__file__).resolve().parents[2] / "examples" / "platoon" / "robust.pi"
PERIOD = 0.1


@functools.cache
def _lowered(path: str) -> ProgramTable:
    from picc.driver import check_file
    from picc.lower import lower

    checked = check_file(path)
    assert checked.ok and checked.program is not None, [str(d) for d in checked.diags]
    table = lower(checked.program, checked.diags)
    assert table is not None
    return table


class _Nowhere:
    """An endpoint on which nothing ever arrives; what is sent is kept."""

    def __init__(self, address: int) -> None:
        self.address = address
        self.sent: list[Message] = []

    def send(self, message: Message, now: float) -> None:
        self.sent.append(message)

    def poll(self, now: float) -> Sequence[Message]:
        return ()

    def failed(self) -> Sequence[Offer | Taken | Withdraw]:
        return ()


def _programs() -> list[tuple[str, ProgramTable, str]]:
    out = []
    for name, table in (("platoon", lowered_platoon()),
                        ("timed", _lowered(str(SPECS / "timed.pi"))),
                        ("robust", _lowered(str(ROBUST)))):
        for role, b in table.behaviors.items():
            entry = b.definitions.get(role)
            if entry is not None and not entry.params:
                out.append((name, table, role))
    return out


@pytest.mark.parametrize("name, table, role", _programs(),
                         ids=[f"{n}-{r}" for n, _, r in _programs()])
def test_skipping_the_periods_of_an_idle_vehicle_leaves_it_as_stepping_them(
        name: str, table: ProgramTable, role: str) -> None:
    """Every role of three programs (steady loops, timers, timed replication,
    automata with guards and with signals only): twins stepped alike until
    one is found idle; from there one is stepped on, with observations that
    change (a guard that read them would fire), the other skips.  The stepped
    twin issues the idle period's commands each period and stays idle; both
    end with the same counters, clock, threads and next output."""
    obs = StaticObservations(default=0.0)
    a = Vehicle(table, 1, role, _Nowhere(1), trace=False)
    b = Vehicle(table, 1, role, _Nowhere(1), trace=False)
    k, idle_at = 0, None
    for k in range(1, 60):
        oa, ob = a.step(k * PERIOD, obs), b.step(k * PERIOD, obs)
        assert oa == ob
        if a.idle_commands() is not None:
            idle_at = k
            break
    if idle_at is None:
        # never idle: something in it is timed, or reads what it observes
        assert name in ("timed", "robust")
        return
    idle = a.idle_commands()
    assert idle is not None and b.idle_commands() == idle
    for j in range(1, 31):
        obs.set("dist_x", value=float(j))           # a guard reading it would fire
        obs.set("dist_y", value=float(j) / 10)
        out = b.step((idle_at + j) * PERIOD, obs)
        assert len(out.commands) == idle and not out.transitions and not out.requests
        assert b.idle_commands() == idle
    a.skip(30, idle, (idle_at + 30) * PERIOD)
    assert a.stats.as_dict() == b.stats.as_dict()
    assert a.now == b.now
    assert repr(a.threads) == repr(b.threads)
    assert a.endpoint.sent == b.endpoint.sent       # type: ignore[attr-defined]
    t = (idle_at + 31) * PERIOD
    assert a.step(t, obs) == b.step(t, obs)


def test_the_platoon_roles_are_idle_with_their_steady_loops_commands() -> None:
    """Leader ('drive each period), Follower ('keep_dist, its Cooperate
    blocked on r once it has started: a call waits a period), Joiner
    (blocked on its Listen, the automaton waiting for a signal)."""
    table = lowered_platoon()
    obs = StaticObservations(default=0.0)
    for role, commands, after in (("Leader", 1, 1), ("Follower", 1, 2), ("Joiner", 0, 1)):
        v = Vehicle(table, 2, role, _Nowhere(2), trace=False)
        for k in range(after):
            assert v.idle_commands() is None, (role, k)     # a thread ready or starting
            v.step(k * PERIOD, obs)
        assert v.idle_commands() == commands, role


def test_a_vehicle_is_not_idle_with_trace_on_a_timer_running_or_a_guard_to_read() -> None:
    obs = StaticObservations(default=0.0)
    traced = Vehicle(lowered_platoon(), 1, "Leader", _Nowhere(1), trace=True)
    traced.step(0.0, obs)
    assert traced.idle_commands() is None               # each period's events differ
    asker = Vehicle(_lowered(str(SPECS / "timed.pi")), 1, "Asker", _Nowhere(1), trace=False)
    for k in range(3):
        asker.step(k * PERIOD, obs)
    assert asker.idle_commands() is None                # its after(2.0) runs
    # a follower in MakeSpace: `when |dist_x(L) - d_x| < eps_x` reads dist_x
    f = Vehicle(lowered_platoon(), 3, "Follower", _Nowhere(3), trace=False)
    f.step(0.0, obs)
    f._latched["align_start"] = 0                       # (no signal latched)
    fired = f._aut.step(["align_start"], obs, f.leader, 0.1)[0]
    assert fired is not None and f.mode == "MakeSpace"
    assert f.idle_commands() is None
