"""``--assume-never SIGNAL``: an explicit assumption about the environment
(the automata's guarded transitions that emit SIGNAL never fire), stated in
the report and carried into the Promela export; a thread waiting for a signal
only those guards emit counts as idle."""

from __future__ import annotations

import json
import os

import pytest

from picc.cli.main import main
from picc.verify.explore import Options
from picc.verify.instance import InstanceError, assume_never, guard_signals, parse_instance
from picc.verify.model import Model
from picc.verify.promela import export_promela
from picc.verify.properties import idle
from picc.verify.run import Report, properties_for, run_verify

from .helpers import ROOT, table, verdicts

ROBUST = os.path.join(ROOT, "examples", "platoon", "robust.pi")


def _verify(instance: str, never: str = "") -> Report:
    t = table(ROBUST)
    inst = parse_instance(instance)
    if never:
        inst = assume_never(inst, t, never)
    props = properties_for(Model(t), inst, ROBUST, None, None, frozenset())
    return run_verify(t, inst, props, Options(), ROBUST)


def test_the_guards_signals_are_what_may_be_assumed_away() -> None:
    assert guard_signals(table(ROBUST)) == {"align_done", "align_off", "leader_lost",
                                            "leave_wanted", "merge_done"}
    with pytest.raises(InstanceError, match="no automaton guard emits abort"):
        assume_never(parse_instance("Follower, Joiner"), table(ROBUST), "abort")


def test_an_assumption_shrinks_the_exploration_and_keeps_the_verdicts() -> None:
    free = _verify("Follower, Joiner")
    kept = _verify("Follower, Joiner", "leave_wanted")
    assert verdicts(kept) == verdicts(free)
    assert kept.result.states * 2 < free.result.states
    # nobody leaves: no state has a vehicle in the automaton's Leaving mode
    assert not any(v[2] == "Leaving" for s in kept.result.store for v in s)
    assert any(v[2] == "Leaving" for s in free.result.store for v in s)


def test_a_wait_only_an_assumed_away_guard_ends_is_idle() -> None:
    m = Model(table(ROBUST))
    quit_ = next(i for i, st in enumerate(m.behaviors["Leader"].states) if st.name == "Quit")
    assert not idle(m, "Leader", quit_)
    m.assume_never(frozenset({"leave_wanted"}))
    assert idle(m, "Leader", quit_)
    # a signal another transition still emits is no assumption's business
    m.assume_never(frozenset({"align_done"}))
    assert not idle(m, "Leader", quit_)


def test_the_report_and_json_state_the_assumption(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["verify", ROBUST, "--instance", "Follower, Joiner", "--assume-never",
            "leave_wanted,leader_lost"]
    assert main(args + ["--no-progress"]) == 1         # joiners_become_followers fails
    out = capsys.readouterr().out
    assert "assumed: no automaton guard that emits `leave_wanted` ever fires" in out
    assert "assumed: no automaton guard that emits `leader_lost` ever fires" in out
    assert main(args + ["--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["assume_never"] == ["leader_lost", "leave_wanted"]
    assert {p["name"]: p["verdict"] for p in data["properties"]}["no_deadlock"] == "holds"


@pytest.mark.parametrize("command", ["verify", "export"])
def test_an_unknown_signal_is_a_usage_error(command: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--promela"] if command == "export" else []
    code = main([command, *extra, ROBUST, "--instance", "Follower, Joiner",
                 "--assume-never", "leave_wantd"])
    err = capsys.readouterr().err
    assert code == 2 and "error[V0015]" in err and "leave_wantd" in err
    assert "guards emit: align_done, align_off, leader_lost, leave_wanted, merge_done" in err


def test_the_export_leaves_the_assumed_away_guards_out() -> None:
    t = table(ROBUST)
    inst = parse_instance("Leader, Follower")
    free = export_promela(t, inst)
    kept = export_promela(t, assume_never(inst, t, "leave_wanted"))
    assert "/* assumed: no automaton guard that emits `leave_wanted` ever fires */" in kept
    # the arms of the environment's process: one fewer per guard assumed away
    # (the leader's Drive and the follower's Follow each have one)
    assert free.count("started && mode[me] ==") - kept.count("started && mode[me] ==") == 2
    # the leader's wait for its exit is an end state
    assert kept.count("end_S") > free.count("end_S")
