"""The robust platoon protocol (examples/platoon/robust.pi) verified: every
property a protocol that may give up can promise holds on a follower and a
joiner (the join: either may also leave, lose its leader and take over, at
any point), with and without loss and crash, and on a leader and two
followers (the leave and handover instance; under loss and crash it is a
longer run, bench/verify_robust.py, and a leader and one follower here) --
while the paper's protocol fails to release its threads once a frame can be
lost."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

REQUIRED = ("no_deadlock", "exclusive_cooperation", "no_orphan_message", "no_stuck_thread")


def _verify(*args: str) -> dict:
    run = subprocess.run([sys.executable, "-m", "picc", "verify", *args, "--json"],
                         capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode in (0, 1), run.stderr
    return json.loads(run.stdout)


@pytest.mark.parametrize("faults", ["", "loss,crash"])
def test_robust_protocol_holds_every_required_property(faults: str) -> None:
    out = _verify("examples/platoon/robust.pi", "--instance", "Follower, Joiner",
                  *(["--faults", faults] if faults else []))
    assert out["faults"] == sorted(f for f in faults.split(",") if f)
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 1000
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")
    # a join may be given up, so not every joiner becomes a follower
    assert verdicts["joiners_become_followers"] == "fails"


def test_a_join_that_can_complete_holds_every_required_property_under_loss_and_crash() -> None:
    # the smallest instance whose joins can complete (the follower has a
    # leader to hand on); nobody leaves (the leave has an instance of its own)
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower, Joiner",
                  "--faults", "loss,crash", "--assume-never", "leave_wanted")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 10000 and out["assume_never"] == ["leave_wanted"]
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")


def test_leaving_and_handing_over_hold_every_required_property() -> None:
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower x2")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 10000
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")


def test_a_handover_holds_every_required_property_under_loss_and_crash() -> None:
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower",
                  "--faults", "loss,crash")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 1000 and out["reductions"]["por"]
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")


@pytest.mark.parametrize("spec", ["examples/platoon/platoon.pi"])
def test_the_papers_protocol_leaves_a_thread_waiting_under_loss(spec: str) -> None:
    out = _verify(spec, "--instance", "Leader, Follower x2, Joiner", "--faults", "loss")
    verdicts = {p["name"]: p for p in out["properties"]}
    stuck = verdicts["no_stuck_thread"]
    assert stuck["verdict"] == "fails"
    assert any("LOST" in step["text"] for step in stuck["counterexample"])


def test_two_followers_and_a_joiner_hold_every_property_when_no_leader_is_lost() -> None:
    # the assumption under which the instance (two followers, two
    # joiners) finishes, on its smallest instance with two followers: both
    # assumptions reported, the join explored under every loss and crash
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower x2, Joiner",
                  "--faults", "loss,crash", "--assume-never", "leave_wanted,leader_lost")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 10000
    assert out["assume_never"] == ["leader_lost", "leave_wanted"]
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")


def test_the_handover_and_the_leave_hold_under_the_controllers_periodic_schedule() -> None:
    # 'shut . 'lead . Leader and 'shut . 'solo . Solo: the signal sent in the
    # period of the role change is the old automaton's (docs/semantics.md,
    # "Roles"), and nothing is dropped
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower",
                  "--schedule", "periodic")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 300
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")


def test_the_join_holds_under_the_controllers_periodic_schedule() -> None:
    # the runs the generated controllers make: one automaton transition a
    # period (signals before guards in robust.pi's modes), a timer due only in
    # a period after the one its wait began
    out = _verify("examples/platoon/robust.pi", "--instance", "Leader, Follower, Joiner",
                  "--assume-never", "leave_wanted,leader_lost", "--schedule", "periodic")
    verdicts = {p["name"]: p["verdict"] for p in out["properties"]}
    assert out["complete"] and out["states"] > 1000
    assert {k: verdicts[k] for k in REQUIRED} == dict.fromkeys(REQUIRED, "holds")
