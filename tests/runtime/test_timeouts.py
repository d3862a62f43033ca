"""after(t) in the runtime: timeout branches, delays, output branches that give
up, timed replication -- over MemoryTransport, in control time (docs/semantics.md,
"Timeouts")."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from picc.runtime import MemoryTransport, StaticObservations, Vehicle
from picc.runtime.ir import ProgramTable

SPEC = Path(__file__).parent / "specs" / "timed.pi"
OBS = StaticObservations(default=0.0)


@functools.cache
def timed() -> ProgramTable:
    from picc.driver import check_file
    from picc.lower import lower

    checked = check_file(str(SPEC))
    assert checked.ok and checked.program is not None, [str(d) for d in checked.diags]
    table = lower(checked.program, checked.diags)
    assert table is not None
    return table


def _pair(a: str, b: str) -> tuple[Vehicle, Vehicle]:
    bus = MemoryTransport()
    return (Vehicle(timed(), 1, a, bus.endpoint(1)), Vehicle(timed(), 2, b, bus.endpoint(2)))


def _run(vehicles, periods: int, period: float = 0.1, start: int = 0):
    """(time, vehicle address, commands) for each period's commands."""
    seen = []
    for k in range(start, start + periods):
        now = k * period
        for v in vehicles:
            out = v.step(now, OBS)
            for name, _ in out.commands:
                seen.append((round(now, 6), v.address, name))
    return seen


def test_an_answer_that_comes_first_wins_over_the_timeout() -> None:
    asker, answerer = _pair("Asker", "Answerer")
    seen = _run([asker, answerer], 40)
    # Wait(z) is current from 0.1 (a call yields once), so it times out at 2.1;
    # the answerer takes z at 0.1, its delay runs from 0.2 (after Reply's call),
    # it offers at 1.2 and the asker takes the answer at 1.3
    assert seen == [(1.3, 1, "drive")]
    assert asker.stats.timeouts == 0 and answerer.stats.timeouts == 1     # the delay


def test_the_timeout_branch_is_taken_at_the_first_period_at_or_after_t() -> None:
    bus = MemoryTransport()
    asker = Vehicle(timed(), 1, "Asker", bus.endpoint(1))      # nobody answers
    seen = _run([asker], 40)
    assert seen == [(2.1, 1, "keep_dist")]
    assert asker.stats.timeouts == 1
    assert asker.threads == ()                                  # nothing is left waiting


@pytest.mark.parametrize("period", [0.1, 0.05, 0.3, 0.7])
def test_timeouts_count_control_time_whatever_the_period(period: float) -> None:
    bus = MemoryTransport()
    asker = Vehicle(timed(), 1, "Asker", bus.endpoint(1))
    seen = _run([asker], int(6 / period), period)
    (t, _, name), = seen
    current = period            # the choice became current in the second period
    assert name == "keep_dist"
    assert current + 2.0 - 1e-9 <= t < current + 2.0 + period - 1e-9


def test_an_answer_arriving_in_the_timeout_period_wins() -> None:
    # the asker's timeout falls due at 2.1; an answer offered at 2.0 arrives in
    # that very period and is taken first
    from picc.runtime import Broadcast, Offer

    bus = MemoryTransport()
    asker = Vehicle(timed(), 1, "Asker", bus.endpoint(1))
    answerer = bus.endpoint(2)                  # a bare endpoint: we answer by hand
    seen = []
    z = None
    for k in range(40):
        now = k * 0.1
        seen += [(round(now, 6), n) for n, _ in asker.step(now, OBS).commands]
        for m in answerer.poll(now):
            if isinstance(m, Broadcast):
                z = m.values[0]                 # the broadcast question
        if k == 20:
            answerer.send(Offer(2, 1, 1, z, (True,)), now)
    assert seen == [(2.1, "drive")]
    assert asker.stats.timeouts == 0


def _giver_with(receiver: str) -> tuple[Vehicle, Vehicle, list]:
    bus = MemoryTransport()
    giver = Vehicle(timed(), 1, "Giver", bus.endpoint(1))
    other = Vehicle(timed(), 2, receiver, bus.endpoint(2))
    return giver, other, _run([giver, other], 50)


def test_an_output_branch_taken_in_time_commits() -> None:
    giver, _, seen = _giver_with("Eager")
    # the giver takes c at 0.1 and offers at 0.2; eager takes it at 0.3 and the
    # Taken reaches the giver at 0.4: its output branch commits
    assert seen == [(0.3, 2, "drive"), (0.4, 1, "drive")]
    assert giver.stats.withdrawals == 0 and giver.stats.timeouts == 0


def test_an_output_branch_gives_up_and_withdraws_its_offer() -> None:
    giver, late, seen = _giver_with("Late")
    # offered at 0.2, timed out at 1.7: the withdrawal reaches the receiver at
    # 1.8, long before it inputs (3.1), so it never gets the value
    assert seen == [(1.7, 1, "keep_dist")]
    assert giver.stats.withdrawals == 1 and late.stats.offers_withdrawn == 1
    assert giver.stats.late_taken == 0
    assert [t.state.name for t in late.threads] == ["Listen.1"]     # still waiting on c


def test_a_receiver_may_take_the_offer_just_as_the_sender_gives_up() -> None:
    giver, racing, seen = _giver_with("Racing")
    # the receiver inputs at 1.7, the period the sender's timeout fires: it takes
    # the offer (the withdrawal is still on its way) and goes on; the sender
    # went the timeout's way and counts the late Taken
    assert seen == [(1.7, 1, "keep_dist"), (1.7, 2, "drive")]
    assert giver.stats.late_taken == 1 and racing.stats.late_withdrawals == 1


def test_a_timed_replication_starts_a_copy_each_period_of_its_timer() -> None:
    bus = MemoryTransport()
    beacon = Vehicle(timed(), 1, "Beacon", bus.endpoint(1))
    for k in range(31):                  # 0.0 .. 3.0 s
        beacon.step(k * 0.1, OBS)
    # the timer starts at 0.0; copies at 0.5, 1.0, ..., 3.0 broadcast once each
    assert beacon.stats.broadcasts == 6
    assert beacon.stats.timeouts == 6


def test_same_inputs_same_trace() -> None:
    runs = []
    for _ in range(2):
        giver, racing, _ = _giver_with("Racing")
        runs.append((giver.stats.as_dict(), racing.stats.as_dict()))
    assert runs[0] == runs[1]
