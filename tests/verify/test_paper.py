"""The paper's protocol (examples/platoon/platoon.pi) and the corrected one
(examples/platoon/platoon_locked.pi) on the instances of requirement 6."""

from __future__ import annotations

from .helpers import LOCKED, PLATOON, verdicts, verify

ALL = ("no_deadlock", "joiners_become_followers", "exclusive_cooperation", "no_orphan_message")


def test_published_one_joiner_verifies_clean() -> None:
    report = verify(PLATOON, "Leader, Follower x2, Joiner")
    assert verdicts(report) == {n: True for n in ALL}
    assert report.result.complete and report.result.states > 100


def test_published_two_joiners_same_follower_share_it() -> None:
    report = verify(PLATOON, "Leader, Follower x2, Joiner@2 x2",
                    only=["exclusive_cooperation"])
    assert verdicts(report) == {"exclusive_cooperation": False}
    steps = report.verdicts[0].steps
    # both joiners' broadcasts reach the follower, and it answers both
    assert sum(1 for s in steps if s.kind == "bcast") == 2
    assert steps[-1].kind == "match" and steps[-1].definition == "Respond"


def test_published_two_joiners_same_follower_deadlock() -> None:
    report = verify(PLATOON, "Leader, Follower x2, Joiner@2 x2", only=["no_deadlock"])
    v = report.verdicts[0]
    assert v.holds is False
    assert "Align.1" in v.reason            # a follower session waits for align_done forever
    dropped = [s for s in v.steps if s.kind == "sigout" and "DROPPED" in s.text]
    assert dropped and "align_start" in dropped[0].text


def test_locked_one_joiner_verifies_clean() -> None:
    report = verify(LOCKED, "Leader, Follower x2, Joiner")
    assert verdicts(report) == {n: True for n in ALL}


def test_locked_two_joiners_same_follower_verify_clean() -> None:
    report = verify(LOCKED, "Leader, Follower x2, Joiner@2 x2")
    assert verdicts(report) == {n: True for n in ALL}
    assert report.result.complete


def test_published_joiners_at_their_own_followers_verify_clean() -> None:
    # the paper's experiment, each joiner picking its own follower (bench/
    # bench_verify.py runs it with four joiners): no follower is shared
    report = verify(PLATOON, "Leader, Follower x2, Joiner@2, Joiner@3")
    assert verdicts(report) == {n: True for n in ALL}
    assert report.result.complete


def test_locked_three_joiners_verify_clean() -> None:
    report = verify(LOCKED, "Leader, Follower x3, Joiner@2, Joiner@3, Joiner@4")
    assert verdicts(report) == {n: True for n in ALL}
    assert report.result.complete



def test_reductions_keep_the_verdicts_on_the_one_joiner_instances() -> None:
    # every property, the eventually-check included, with and without symmetry
    # and partial-order reduction (the full state spaces: 990 and 1890 states)
    for path in (PLATOON, LOCKED):
        full = verify(path, "Leader, Follower, Joiner", symmetry=False, por=False)
        reduced = verify(path, "Leader, Follower, Joiner")
        assert full.result.complete and reduced.result.complete
        assert verdicts(full) == verdicts(reduced) == {n: True for n in ALL}
        assert reduced.result.states * 10 < full.result.states
