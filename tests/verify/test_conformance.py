"""Conformance: the π-level trace of a join run by the runtime's engine (the
generated code's scheduler) over the in-memory transport is a path of the
verified model; a trace the protocol cannot produce is not."""

from __future__ import annotations

import sys
from pathlib import Path

from picc.runtime.values import Vid
from picc.verify.conformance import accepts, observed, semantics_for_traces
from picc.verify.instance import parse_instance
from picc.verify.model import Model

from .helpers import LOCKED, PLATOON, table

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "runtime"))
from join import Scenario


def _join_trace(path: str, periods: int = 80) -> tuple[list, object]:
    t = table(path)
    sc = Scenario(t, [(1, "Leader", None), (2, "Follower", 1), (3, "Follower", 1),
                      (4, "Joiner", None)], {4: 2})
    sc.run(periods)
    assert [v.role for v in sc.vehicles] == ["Leader", "Follower", "Follower", "Follower"]
    return sc.events(), t


def test_simulated_join_is_a_path_of_the_model() -> None:
    events, t = _join_trace(PLATOON)
    m = Model(t)
    sem = semantics_for_traces(m, parse_instance("Leader, Follower x2, Joiner@2"))
    result = accepts(sem, events)
    assert result.accepted, (result.matched, result.total, result.failed_at)
    kinds = {e.kind for e in observed(m, events)}
    assert {"bcast", "recv", "service", "answer", "sig_out", "sig_in", "role"} <= kinds


def test_locked_protocol_join_is_a_path_of_its_model() -> None:
    events, t = _join_trace(LOCKED)
    sem = semantics_for_traces(Model(t), parse_instance("Leader, Follower x2, Joiner@2"))
    assert sem is not None and accepts(sem, events).accepted


def test_a_tampered_trace_is_rejected() -> None:
    events, t = _join_trace(PLATOON)
    m = Model(t)
    sem = semantics_for_traces(m, parse_instance("Leader, Follower x2, Joiner@2"))
    # the follower that said nothing about its leader claims it sent vehicle 3
    k = next(i for i, e in enumerate(events) if e.kind == "recv" and e.vehicle == 4
             and e.values and isinstance(e.values[0], Vid))
    bad = list(events)
    bad[k] = bad[k]._replace(values=(Vid(3),))
    result = accepts(sem, bad)
    assert not result.accepted
    assert result.failed_at == bad[k]


def test_a_trace_of_the_wrong_instance_is_rejected() -> None:
    events, t = _join_trace(PLATOON)
    # in this model the join rule picks vehicle 3, not 2: the True answer cannot happen
    sem = semantics_for_traces(Model(t), parse_instance("Leader, Follower x2, Joiner@3"))
    assert not accepts(sem, events).accepted


def test_simulated_join_from_the_can_log_is_a_path_of_the_model(tmp_path: object) -> None:
    """The simulator runs the generated controllers over its CAN bus; the π
    messages read back from its candump log are a path of the verified model of
    the same scenario."""
    from picc.can.logs import read_pi_events
    from picc.cli.main import main
    from picc.verify.conformance import accepts_bus, bus_messages
    from picc.verify.instance import load_scenario

    from .helpers import SPECS

    scenario = f"{SPECS}/join_small.toml"
    out = f"{tmp_path}/sim"
    assert main(["simulate", scenario, "--out", out, "--no-progress"]) == 0
    messages = bus_messages(read_pi_events(f"{out}/can.log"))
    kinds = [m[0] for m in messages]
    assert kinds.count("bcast") == 1 and kinds.count("send") >= 8
    sem = semantics_for_traces(Model(table(PLATOON)), load_scenario(scenario))
    assert accepts_bus(sem, messages).accepted
    # the joiner's last message to its follower, said by the other follower instead
    k = max(i for i, m in enumerate(messages) if m[0] == "send")
    kind, src, dst, text = messages[k]
    wrong = messages[:k] + [(kind, src, 3 if dst == 2 else 2, text)]
    assert not accepts_bus(sem, wrong).accepted
