"""Timeouts and faults in the verifier: ``after(t)`` explored untimed,
``--faults loss,crash``, the no_stuck_thread property, and received values
that do not fit their use dropped and counted as the runtime does."""

from __future__ import annotations

import json

import pytest

from picc.cli.main import main

from .helpers import PLATOON, spec, verdicts, verify

TIMED = spec("timed/handshake_timed")
# every property but joiners_become_followers, each holding
ALL_HOLD = dict.fromkeys(
    ("no_deadlock", "exclusive_cooperation", "no_orphan_message", "no_stuck_thread"), True)


def _fault_id(faults: frozenset[str]) -> str:
    # sorted: a frozenset's own order changes with the hash seed, and pytest-xdist
    # refuses to run when its workers collect different test ids
    return ",".join(sorted(faults)) or "none"


def test_platoon_under_loss_fails_no_stuck_thread_with_the_lost_answer(
        capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["verify", PLATOON, "--instance", "Leader, Follower x2, Joiner", "--faults",
                 "loss", "--property", "no_stuck_thread"])
    out = capsys.readouterr().out
    assert code == 1
    assert "no_stuck_thread: FAILS" in out
    # the counterexample names the lost message in spec terms
    assert "is LOST (the CAN layer's retries run out)" in out
    assert "platoon.pi:" in out and "(its offer was lost)" in out


def test_platoon_without_faults_has_no_stuck_thread_property() -> None:
    names = set(verdicts(verify(PLATOON, "Leader, Follower x2, Joiner")))
    assert "no_stuck_thread" not in names                 # untimed spec, no faults


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss"}), frozenset({"crash"}),
                                    frozenset({"loss", "crash"})])
def test_timed_handshake_survives_every_fault(faults: frozenset[str]) -> None:
    report = verify(TIMED, "Leader, Follower x2", faults=faults)
    assert verdicts(report) == {"no_deadlock": True, "exclusive_cooperation": True,
                                "no_orphan_message": True, "no_stuck_thread": True}


def test_untimed_handshake_gets_stuck_under_loss() -> None:
    v = verify(spec("handshake"), "Leader, Follower", faults=frozenset({"loss"}))
    assert verdicts(v)["no_stuck_thread"] is False
    assert verdicts(verify(spec("handshake"), "Leader, Follower"))["no_deadlock"] is True


def test_crash_leaves_a_partner_waiting() -> None:
    # without timeouts, a follower crashing after the leader's broadcast
    # leaves the leader waiting for its answer for ever
    v = verify(spec("handshake"), "Leader, Follower", faults=frozenset({"crash"}))
    got = next(x for x in v.verdicts if x.name == "no_stuck_thread")
    assert got.holds is False
    assert any("CRASHES" in s.text for s in got.steps)


def test_loss_of_a_broadcast_reaches_a_subset() -> None:
    # one leader broadcast, two followers: with loss a state where only one
    # follower heard it exists (the exploration is larger than without)
    plain = verify(TIMED, "Leader, Follower x2")
    lossy = verify(TIMED, "Leader, Follower x2", faults=frozenset({"loss"}))
    assert lossy.result.states > plain.result.states


def test_timeout_and_delay_fire_untimed() -> None:
    v = verify(spec("timed/delay"), "Leader")
    assert v.ok and v.result.states > 3


def test_values_that_do_not_fit_are_dropped_and_counted(
        capsys: pytest.CaptureFixture[str]) -> None:
    # the follower answers with its vehicle id where the leader needs a channel
    assert main(["verify", spec("timed/hostile"), "--instance", "Leader, Follower",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rejected_values"] > 0
    assert {p["verdict"] for p in data["properties"]} == {"holds"}


def test_wrong_arity_is_refused() -> None:
    v = verify(spec("arity"), "Leader")
    assert verdicts(v)["no_deadlock"] is False and v.result.rejected > 0


@pytest.mark.parametrize("bad", ["drop", "loss,typo", "crash;loss"])
def test_bad_faults_are_a_usage_error(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", TIMED, "--instance", "Leader, Follower", "--faults", bad]) == 2
    assert "V0007" in capsys.readouterr().err


def test_export_carries_loss_and_crash(capsys: pytest.CaptureFixture[str]) -> None:
    hs = spec("handshake")
    assert main(["export", "--promela", hs, "--instance", "Leader, Follower",
                 "--faults", "loss"]) == 0
    model = capsys.readouterr().out
    assert "peer[" in model and '"@E lost' in model and "Crash" not in model
    assert main(["export", "--promela", hs, "--instance", "Leader, Follower",
                 "--faults", "loss,crash"]) == 0
    model = capsys.readouterr().out
    # a crash process that stops any set of vehicles, each vehicle's processes
    # left by an escape once their vehicle has crashed
    assert "proctype Crash()" in model and "run Crash();" in model
    assert '"@E crash 1\\n"' in model and '"@E crash 2\\n"' in model
    assert model.count("} unless { atomic { crashed[me] ->") >= 2
    assert "peer[" in model
    assert main(["export", "--promela", hs, "--instance", "Leader", "--faults", "x"]) == 2
    assert "V0007" in capsys.readouterr().err


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss"}), frozenset({"crash"}),
                                    frozenset({"loss", "crash"})], ids=_fault_id)
@pytest.mark.parametrize("reduced", [True, False], ids=["reduced", "full"])
def test_a_server_loop_through_several_definitions_waits_idle(
        faults: frozenset[str], reduced: bool) -> None:
    # serving one request at a time through Offer and Hear and back to Serve,
    # every wait timed: a leader waiting at Serve is idle, under every fault
    report = verify(spec("timed/serialserver"), "Leader, Follower x2", faults=faults,
                    symmetry=reduced, por=reduced)
    got = verdicts(report)
    assert got["no_deadlock"] and got["no_stuck_thread"], got
    assert report.result.complete


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss"})], ids=_fault_id)
def test_a_loop_with_a_way_out_is_no_server(faults: frozenset[str]) -> None:
    # the same loop with a timeout that leaves it: waiting at Serve is then a
    # deadlock once the followers are done, and the counterexample says where
    report = verify(spec("timed/serialescape"), "Leader, Follower x2", faults=faults)
    got = verdicts(report)
    assert not got["no_deadlock"] and not got["no_stuck_thread"], got
    v = next(v for v in report.verdicts if v.name == "no_deadlock")
    assert "vehicle 1 at Serve" in v.reason


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss", "crash"})], ids=_fault_id)
def test_an_answer_latched_for_a_thread_that_gave_up_reaches_the_next_round(
        faults: frozenset[str]) -> None:
    # the defect class robust.pi's first port version had: a car gives up
    # waiting for align_done just as its automaton emits it; the next round
    # takes the latched align_done and sends merge_start too early
    report = verify(spec("timed/stale_answer"), "Leader", faults=faults)
    assert verdicts(report)["no_orphan_message"] is False
    v = next(v for v in report.verdicts if v.name == "no_orphan_message")
    assert "`merge_start`" in v.reason
    kinds = [s.text for s in v.steps]
    assert any("timeout branch is taken" in k for k in kinds)
    assert any("takes signal align_done" in k for k in kinds)


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss"}), frozenset({"crash"}),
                                    frozenset({"loss", "crash"})], ids=_fault_id)
def test_one_answer_per_request_leaves_nothing_latched(faults: frozenset[str]) -> None:
    # the cure: the automaton answers every align_start once (align_done or
    # align_off) and a car that gives up takes that answer before asking again
    report = verify(spec("timed/stale_answer_fixed"), "Leader", faults=faults)
    assert verdicts(report) == ALL_HOLD


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss", "crash"})], ids=_fault_id)
def test_a_lock_released_on_leaving_lets_a_session_reach_the_role_change(
        faults: frozenset[str]) -> None:
    # the defect class robust.pi's followers had until a leave shut their
    # lock: the server serves a session as the follower leaves, or after
    report = verify(spec("timed/open_on_leave"), "Leader, Follower", faults=faults)
    assert verdicts(report)["no_orphan_message"] is False
    v = next(v for v in report.verdicts if v.name == "no_orphan_message")
    # the leave's solo reaches the automaton busy with the session, or the
    # session's align_start reaches SoloHA
    assert "it is dropped" in v.reason
    assert "`solo`" in v.reason or "`align_start`" in v.reason
    kinds = [s.text for s in v.steps]
    assert any("takes signal leave_wanted" in k for k in kinds)
    assert any("signal 'align_start" in k for k in kinds)


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss"}), frozenset({"crash"}),
                                    frozenset({"loss", "crash"})], ids=_fault_id)
def test_a_lock_shut_on_leaving_refuses_every_later_session(faults: frozenset[str]) -> None:
    report = verify(spec("timed/shut_on_leave"), "Leader, Follower", faults=faults)
    assert verdicts(report) == ALL_HOLD
