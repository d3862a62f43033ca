"""Small specs that must deadlock and small specs that must not: the verdict of
every built-in property and the length of each counterexample, with the
reductions on and off (the verdicts must not depend on them)."""

from __future__ import annotations

import pytest

from .helpers import lengths, spec, verdicts, verify

H, F = True, False
CORPUS = [
    # spec, instance, verdicts (deadlock, exclusive, orphan), counterexample lengths
    ("handshake", "Leader, Follower", (H, H, H), {}),
    ("handshake", "Leader, Follower x2", (F, H, F), {"no_deadlock": 7, "no_orphan_message": 7}),
    ("crossed", "Leader", (F, H, H), {"no_deadlock": 0}),
    ("server", "Leader", (H, H, H), {}),
    ("loop", "Leader, Follower x2", (H, H, H), {}),
    ("dropped", "Leader", (H, H, F), {"no_orphan_message": 2}),
    ("signals", "Leader", (H, H, H), {}),
    # only one of two orders fails: the reductions must keep both
    ("lockorder", "Leader", (F, H, F), {"no_deadlock": 1, "no_orphan_message": 1}),
    ("race", "Leader", (F, H, F), {"no_deadlock": 2, "no_orphan_message": 1}),
]
NAMES = ("no_deadlock", "exclusive_cooperation", "no_orphan_message")


@pytest.mark.parametrize("name,instance,expected,lens", CORPUS,
                         ids=[f"{c[0]}[{c[1]}]" for c in CORPUS])
@pytest.mark.parametrize("reduced", [True, False], ids=["reduced", "full"])
def test_verdict(name: str, instance: str, expected: tuple[bool, ...], lens: dict[str, int],
                 reduced: bool) -> None:
    report = verify(spec(name), instance, symmetry=reduced, por=reduced)
    got = verdicts(report)
    assert tuple(got[n] for n in NAMES) == expected
    assert lengths(report) == lens
    assert report.result.complete


def test_deadlock_reason_names_the_blocked_threads() -> None:
    report = verify(spec("crossed"), "Leader")
    v = next(v for v in report.verdicts if v.name == "no_deadlock")
    assert "vehicle 1 at Leader.2" in v.reason and "vehicle 1 at Leader.5" in v.reason


def test_counterexample_steps_carry_vehicle_definition_and_line() -> None:
    report = verify(spec("handshake"), "Leader, Follower x2")
    v = next(v for v in report.verdicts if v.name == "no_deadlock")
    first = v.steps[0]
    assert (first.kind, first.vehicle, first.behavior, first.definition) == (
        "bcast", 1, "Leader", "Leader")
    assert first.line == 5
    assert "blocked: vehicle 3 at Follower.2" in v.reason or "vehicle 2 at Follower.2" in v.reason


def test_reductions_shrink_the_state_space() -> None:
    full = verify(spec("loop"), "Leader, Follower x2", symmetry=False, por=False)
    reduced = verify(spec("loop"), "Leader, Follower x2")
    assert reduced.result.states < full.result.states
