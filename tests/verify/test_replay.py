"""Counterexamples replayed on the runtime's engine (the generated code's
scheduler) show the same behaviour: the same π events, the same violation."""

from __future__ import annotations

from picc.verify.conformance import accepts, semantics_for_traces
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.replay import replay

from .helpers import PLATOON, spec, table, verify


def test_deadlock_replays_event_for_event() -> None:
    path, inst = spec("handshake"), "Leader, Follower x2"
    v = verify(path, inst, only=["no_deadlock"]).verdicts[0]
    assert v.holds is False
    rp = replay(table(path), parse_instance(inst), v.labels)
    assert rp.same and rp.matched == rp.expected > 0
    # the engine is stuck where the verifier said: the second follower's reply waits
    stuck = [a for a, ts in rp.threads.items() if ts]
    assert len(stuck) == 1 and rp.threads[stuck[0]] == ["Follower.Follower.2"]
    assert f"vehicle {stuck[0]} at Follower.2" in v.reason


def test_two_joiners_on_one_follower_replay_on_the_engine() -> None:
    inst = "Leader, Follower x2, Joiner@2 x2"
    v = verify(PLATOON, inst, only=["exclusive_cooperation"]).verdicts[0]
    t = table(PLATOON)
    rp = replay(t, parse_instance(inst), v.labels)
    assert rp.matched == rp.expected           # every π event of the counterexample happened
    assert max(rp.peak.values()) == 2           # and a follower is committed to both joiners
    # what the engine did is a path of the verified model
    sem = semantics_for_traces(Model(t), parse_instance(inst))
    assert accepts(sem, rp.events).accepted
