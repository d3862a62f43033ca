"""The partial-order reduction's analysis of what a vehicle's threads may do
before a candidate step (picc/verify/por.py): a thread queued behind a lock
its holder keeps cannot interfere; once it holds the lock, it can."""

from __future__ import annotations

from picc.verify.explore import Explorer, Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.por import private_names
from picc.verify.run import properties_for
from picc.verify.state import THREADS, GState
from picc.verify.step import Semantics

from .helpers import spec, table, verdicts, verify

GATED = spec("gated")


def _explorer() -> tuple[Explorer, Semantics, Model]:
    t = table(GATED)
    inst = parse_instance("Leader")
    model = Model(t)
    sem = Semantics(model, inst, freeze_inert=True)
    props = properties_for(model, inst, GATED, None, None)
    return Explorer(model, sem, props, Options()), sem, model


def _after_acquire(sem: Semantics, model: Model, who: str) -> GState:
    """The start state, then ``who`` (Hold or Later) takes the lock."""
    s = sem.initial()
    for lab, s2 in sem.successors(s):
        if lab[0] == "send" and model.info[lab[3]].def_of[lab[4]] == who:
            return s2
    raise AssertionError(f"{who} cannot take the lock")


def _states(model: Model, s: GState) -> list[str]:
    return sorted(model.behaviors[t[0]].states[t[1]].name for t in s[0][THREADS])


def test_the_lock_names_are_the_vehicles_own() -> None:
    _, sem, model = _explorer()
    s = sem.initial()
    assert len(private_names(model, s, 0)) == 2          # acq and rel


def test_a_thread_queued_behind_the_lock_cannot_interfere() -> None:
    ex, sem, model = _explorer()
    s = _after_acquire(sem, model, "Hold")
    assert _states(model, s) == ["Hold.1", "Later", "Lock.1"]
    eff, _ = ex.future.may_do(s, 0, frozenset(), True, False, sem.frozen)
    assert ("sigout", "align_start") not in eff
    steps = ex.vehicle_ample(s, 0, True)
    assert steps is not None and [lab[0] for lab, _ in steps] == ["guard"]


def test_a_thread_holding_the_lock_races_the_automaton() -> None:
    ex, sem, model = _explorer()
    s = _after_acquire(sem, model, "Later")
    eff, _ = ex.future.may_do(s, 0, frozenset(), True, False, sem.frozen)
    assert ("sigout", "align_start") in eff
    steps = ex.vehicle_ample(s, 0, True)
    assert steps is None or all(lab[0] != "guard" for lab, _ in steps)


def test_reduced_and_full_agree_on_the_gated_spec() -> None:
    red = verify(GATED, "Leader")
    full = verify(GATED, "Leader", symmetry=False, por=False)
    assert verdicts(red) == verdicts(full)
    assert verdicts(red)["no_orphan_message"] is False   # Later first: align_start dropped
    assert red.result.states < full.result.states
