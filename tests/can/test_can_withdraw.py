"""An output branch that gives up over CAN: PI_WITHDRAW reaches the receiver
after the offer it withdraws, a late Taken still reaches the runtime (counted
as late), and the outcomes are those over MemoryTransport
(tests/runtime/test_timeouts.py), with and without frame loss."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from picc.can.codegen import load_interface
from picc.can.simbus import Faults, SimBus
from picc.driver import check_file
from picc.lower import lower
from picc.runtime import StaticObservations, Vehicle
from picc.runtime.ir import ProgramTable

SPEC = Path(__file__).resolve().parents[1] / "runtime" / "specs" / "timed.pi"
OBS = StaticObservations(default=0.0)


@cache
def timed() -> ProgramTable:
    checked = check_file(str(SPEC))
    table = lower(checked.program, checked.diags)
    assert table is not None
    return table


def _run(receiver: str, loss: float = 0.0, seed: int = 1):
    codec = load_interface(timed(), "timed")
    bus = SimBus(500_000, seed=seed, faults=Faults(loss=loss))
    giver = Vehicle(timed(), 1, "Giver", bus.endpoint(1, codec))
    other = Vehicle(timed(), 2, receiver, bus.endpoint(2, codec))
    kinds: list[str] = []

    def listen(msg) -> None:
        try:
            kinds.append(codec.decode_frame(msg.arbitration_id, bytes(msg.data))[0])
        except codec.DecodeError:
            kinds.append("undecodable")
    bus.add_listener(listen)
    seen = []
    for k in range(80):
        now = round(k * 0.1, 6)
        for v in (giver, other):
            seen += [(now, v.address, n) for n, _ in v.step(now, OBS).commands]
        bus.advance(now + 0.1)
    giver.kinds = kinds
    return giver, other, seen


def test_an_offer_taken_in_time_commits_over_can() -> None:
    giver, _, seen = _run("Eager")
    assert seen == [(0.3, 2, "drive"), (0.4, 1, "drive")]
    assert giver.stats.withdrawals == 0


def test_a_withdrawn_offer_is_dropped_by_the_receiver_over_can() -> None:
    giver, late, seen = _run("Late")
    assert seen == [(1.7, 1, "keep_dist")]
    assert giver.stats.withdrawals == 1 and late.stats.offers_withdrawn == 1
    assert [t.state.name for t in late.threads] == ["Listen.1"]
    assert giver.kinds.count("withdraw") == 1            # one PI_WITHDRAW frame, not lost


def test_a_late_taken_still_reaches_the_giver_over_can() -> None:
    giver, racing, seen = _run("Racing")
    assert seen == [(1.7, 1, "keep_dist"), (1.7, 2, "drive")]
    assert giver.stats.late_taken == 1 and racing.stats.late_withdrawals == 1
    assert giver.stats.misrouted == 0


@pytest.mark.parametrize("seed", range(8))
def test_under_frame_loss_the_sender_always_gets_on(seed: int) -> None:
    # 30 % of frames lost: whichever way each exchange goes, the giver ends in
    # one of its two branches, never stuck, and a receiver that got the value
    # means the giver either committed or counted the Taken as late
    giver, _, seen = _run("Racing", loss=0.3, seed=seed)
    mine = [n for _, a, n in seen if a == 1]
    if giver.stats.broadcasts_received == 0:     # the question itself was lost
        assert mine == [] and [t.state.name for t in giver.threads] == ["Giver"]
        return
    assert mine in (["drive"], ["keep_dist"])
    got = any(a == 2 for _, a, _ in seen)
    if got and mine == ["keep_dist"]:
        # the receiver took it as the sender gave up: the sender withdrew it and
        # its Taken came back late
        assert giver.stats.withdrawals == 1 and giver.stats.late_taken == 1
    if not got:
        assert mine == ["keep_dist"]
    assert giver.threads == ()
