"""The partial-order reduction under ``--faults crash`` (picc/verify/por.py,
``crash_absorbs``): an ample set of one vehicle's steps is taken alone when a
crash of that vehicle after any of its steps reaches the state a crash before
it does.  The reduced exploration must give the verdicts of the full one, on
the corpus, on generated specs and on the platoon protocols, and be smaller."""

from __future__ import annotations

import glob
import os
from typing import Any

import pytest

from picc.verify.explore import Explorer, Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.por import crash_absorbs
from picc.verify.run import properties_for
from picc.verify.state import LDR, GState
from picc.verify.step import Semantics

from .helpers import (
    LOCKED,
    PLATOON,
    SPECS,
    corpus_instance,
    generated_specs,
    spec,
    table,
    verdicts,
    verify,
)

CRASH = frozenset({"crash"})
LOSS_CRASH = frozenset({"loss", "crash"})
FULL_CAP = 12_000                  # states of a full exploration worth comparing
TIMED_SPECS = sorted(glob.glob(os.path.join(SPECS, "timed", "*.pi")))


def _agree(path: str, instance: str, faults: frozenset[str]) -> tuple[int, int]:
    red = verify(path, instance, faults=faults)
    full = verify(path, instance, faults=faults, por=False)
    assert red.result.complete and full.result.complete
    assert red.options.por and not full.options.por
    assert verdicts(red) == verdicts(full), (path, instance, faults)
    return red.result.states, full.result.states


@pytest.mark.parametrize("path", TIMED_SPECS, ids=[os.path.basename(p) for p in TIMED_SPECS])
@pytest.mark.parametrize("faults", [CRASH, LOSS_CRASH], ids=["crash", "loss,crash"])
def test_reduced_and_full_agree_on_the_timed_corpus_under_crash(path: str,
                                                                faults: frozenset[str]) -> None:
    red, full = _agree(path, corpus_instance(path), faults)
    assert red <= full


@pytest.mark.parametrize("path,instance", [
    (spec("handshake"), "Leader, Follower x2"),        # a crash leaves the partner waiting
    (spec("lockcommit"), "Leader"),
    (spec("gated"), "Leader"),                         # the automaton's own steps
    (spec("signals"), "Leader"),
    (PLATOON, "Leader, Follower, Joiner"),
    (LOCKED, "Leader, Follower, Joiner"),
])
def test_reduced_and_full_agree_on_the_corpus_under_loss_and_crash(path: str,
                                                                   instance: str) -> None:
    red, full = _agree(path, instance, LOSS_CRASH)
    assert red <= full


def test_the_reduction_works_under_crash() -> None:
    # before, crash switched ample sets off; on the paper's protocol they
    # now cut the state space by more than half
    red, full = _agree(PLATOON, "Leader, Follower, Joiner", CRASH)
    assert red * 2 < full


@pytest.mark.parametrize("faults", [frozenset(), CRASH, LOSS_CRASH],
                         ids=["none", "crash", "loss,crash"])
def test_generated_specs_agree_with_and_without_the_reduction(faults: frozenset[str],
                                                              tmp_path: object) -> None:
    # seed 16 (none and crash): an inert thread inside a timed replication's
    # body was frozen, so the replication never started another copy and the
    # reduced exploration found a deadlock the full one does not have.
    # A spec whose full exploration passes FULL_CAP states is left out: two of
    # the first forty (217,360 and 139,968 states) took 93 % of the test's time.
    compared = 0
    for path, g in generated_specs(tmp_path, range(50), depth=3, size=5, faults=False):
        full = verify(path, g.instance, faults=faults, por=False, max_states=FULL_CAP)
        if not full.result.complete:
            continue
        red = verify(path, g.instance, faults=faults)
        assert red.result.complete and red.options.por
        assert verdicts(red) == verdicts(full), (g.text, g.instance, faults)
        assert red.result.states <= full.result.states
        compared += 1
    assert compared >= 35


def _sem(path: str, instance: str) -> tuple[Semantics, Explorer]:
    t = table(path)
    inst = parse_instance(instance)
    model = Model(t)
    sem = Semantics(model, inst, freeze_inert=True, faults=CRASH)
    props = properties_for(model, inst, path, None, None, CRASH)
    return sem, Explorer(model, sem, props, Options(faults=CRASH))


def _steps_by_kind(path: str, instance: str, limit: int = 300
                   ) -> dict[str, list[tuple[GState, int, tuple[Any, GState]]]]:
    """Steps of the first ``limit`` reachable states (breadth first), by
    label kind: (state, the vehicle that took it, (label, successor))."""
    sem, _ = _sem(path, instance)
    seen = {sem.initial()}
    todo = [sem.initial()]
    out: dict[str, list[tuple[GState, int, tuple[Any, GState]]]] = {}
    while todo and len(seen) < limit:
        s = todo.pop(0)
        for a in range(len(s)):
            for lab, s2 in sem.vehicle_steps(s, a):
                out.setdefault(lab[0], []).append((s, a, (lab, s2)))
                if s2 not in seen:
                    seen.add(s2)
                    todo.append(s2)
    return out


def test_a_vehicles_own_steps_are_absorbed_by_its_crash() -> None:
    steps = _steps_by_kind(PLATOON, "Leader, Follower, Joiner", 2000)
    # new names, automaton guards and signals change only what a crash wipes
    for kind in ("fresh", "guard", "sigout", "sigin"):
        assert steps.get(kind), kind
        for s, a, step in steps[kind]:
            assert crash_absorbs(s, a, [step]), step[0]


def test_a_step_that_moves_another_vehicle_or_the_register_is_not_absorbed() -> None:
    steps = _steps_by_kind(PLATOON, "Leader, Follower, Joiner", 2000)
    between = [x for x in steps["send"] if x[2][0][1] != x[2][0][2]]
    assert between and not any(crash_absorbs(s, a, [st]) for s, a, st in between)
    heard = [x for x in steps["bcast"] if x[2][0][5]]       # taken by some vehicle
    assert heard and not any(crash_absorbs(s, a, [st]) for s, a, st in heard)
    register = [x for x in steps["cmd"] if x[2][1][x[1]][LDR] != x[0][x[1]][LDR]]
    assert register and not any(crash_absorbs(s, a, [st]) for s, a, st in register)


def test_the_reports_say_the_reduction_is_on_under_crash() -> None:
    report = verify(spec("timed/handshake_timed"), "Leader, Follower", faults=LOSS_CRASH)
    assert report.options.por


def test_a_join_rule_with_nobody_to_pick_says_no() -> None:
    # the joiner's only possible partner took over as the leader and crashed:
    # the rule answers False (the join gives up by its timeouts) instead of
    # leaving the request unanswered for ever
    sem, _ = _sem(PLATOON, "Follower, Joiner")
    s = sem.initial()
    lead = list(s)
    lead[0] = ("Leader",) + lead[0][1:]
    answers = sem._answers(tuple(lead), 1, "join_ok", (None,), 1)
    assert answers == [((False,), None)]
    # with a follower there, the rule picks it
    picks = sem._answers(s, 1, "join_ok", (None,), 1)
    assert [p for _, p in picks] == [1]
