"""The periodic schedule (``picc verify --schedule periodic``): a step is one
control period of one vehicle as the runtime computes it, so that every
counterexample replays on the generated controllers with the same events."""

from __future__ import annotations

from functools import cache

import pytest

from picc.verify.explore import Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.periodic import PeriodicSemantics, flatten
from picc.verify.replay import replay_periodic
from picc.verify.run import Report, properties_for, run_verify

from .helpers import PLATOON, spec, table, verify
from .test_verdicts import CORPUS, NAMES

FLAW = "Leader, Follower x2, Joiner@2 x2"
SAFETY = ["no_deadlock", "exclusive_cooperation", "no_orphan_message"]


@cache
def periodic(path: str, inst: str, only: tuple[str, ...] | None = None) -> Report:
    t = table(path)
    i = parse_instance(inst)
    props = properties_for(Model(t), i, path, None, list(only) if only else None)
    return run_verify(t, i, props, Options(schedule="periodic"), path)


def test_every_counterexample_of_the_papers_flaw_replays_with_the_same_events() -> None:
    report = periodic(PLATOON, FLAW, tuple(SAFETY))
    assert {v.name: v.holds for v in report.verdicts} == {n: False for n in SAFETY}
    t = table(PLATOON)
    for v in report.verdicts:
        assert all(lab[0] == "period" for lab in v.labels)
        rp = replay_periodic(t, parse_instance(FLAW), v.labels)
        assert rp.same, (v.name, rp.divergence)
        assert rp.periods == len(v.labels) and len(rp.events) == rp.expected > 20
    by = {v.name: v for v in report.verdicts}
    # both joiners' requests reach the follower, which answers both of them
    steps = flatten(by["exclusive_cooperation"].labels)
    assert {s[1] for s in steps if s[0] == "bcast"} == {4, 5}
    takes = [s for s in steps if s[0] == "send" and s[2] == 2 and s[1] in (4, 5)]
    assert {s[1] for s in takes} == {4, 5}
    # the second session's align_start is dropped: the follower is in MakeSpace
    assert "align_start" in by["no_orphan_message"].reason
    assert "vehicle 2 at Align.1" in by["no_deadlock"].reason


def test_one_joiner_holds_every_property_under_the_periodic_schedule() -> None:
    report = periodic(PLATOON, "Leader, Follower x2, Joiner")
    assert report.result.complete
    assert {v.name: v.holds for v in report.verdicts} == {
        "no_deadlock": True, "joiners_become_followers": True,
        "exclusive_cooperation": True, "no_orphan_message": True}


def test_a_deadlock_of_a_small_spec_replays_period_by_period() -> None:
    path = spec("handshake")
    inst = "Leader, Follower x2"
    v = periodic(path, inst, ("no_deadlock",)).verdicts[0]
    assert v.holds is False
    rp = replay_periodic(table(path), parse_instance(inst), v.labels)
    assert rp.same, rp.divergence
    # the engine is stuck where the verifier said
    stuck = [a for a, ts in rp.threads.items() if any(x.startswith("Follower.Follower.") for x in ts)]
    assert stuck and all(f"vehicle {a} at Follower." in v.reason for a in stuck)


def test_a_changed_counterexample_does_not_replay() -> None:
    # the comparison can fail: a period whose command differs, a period of
    # another vehicle, a service answered otherwise
    v = periodic(PLATOON, FLAW, tuple(SAFETY)).verdicts[1]
    t = table(PLATOON)
    i = parse_instance(FLAW)
    labels = list(v.labels)
    k = next(n for n, lab in enumerate(labels) if any(s[0] == "query" for s in lab[4]))
    lab = labels[k]
    subs = tuple(s[:5] + (tuple(reversed(s[5])) + (None,),) if s[0] == "query" else s
                 for s in lab[4])
    bad = labels[:k] + [lab[:4] + (subs,) + lab[5:]] + labels[k + 1:]
    rp = replay_periodic(t, i, bad)
    assert not rp.same and f"period {k + 1}" in rp.divergence and "query" in rp.divergence
    swapped = labels[:k] + [(lab[0], 1) + lab[2:]] + labels[k + 1:]
    rp = replay_periodic(t, i, swapped)
    assert not rp.same and f"period {k + 1}, vehicle 1" in rp.divergence


TIMED = [("timed/handshake_timed", "Leader, Follower x2"), ("timed/delay", "Leader"),
         ("timed/giveup", "Leader, Follower"), ("timed/retry", "Leader, Follower")]


@pytest.mark.parametrize("name,inst", [(n, i) for n, i, _, _ in CORPUS] + TIMED)
def test_the_corpus_under_the_periodic_schedule(name: str, inst: str) -> None:
    """What holds for every interleaving holds for the periodic runs (they are
    among them); whatever fails under the periodic schedule replays."""
    path = spec(name)
    every = verify(path, inst, only=NAMES)
    report = periodic(path, inst, NAMES)
    assert report.result.complete or report.result.stopped
    t = table(path)
    for v, w in zip(report.verdicts, every.verdicts):
        assert v.name == w.name
        if w.holds:
            assert v.holds, (name, v.name, v.reason)
        if v.holds is False:
            rp = replay_periodic(t, parse_instance(inst), v.labels)
            assert rp.same, (name, v.name, rp.divergence)


def test_timeouts_fire_only_in_a_period_after_a_long_wait() -> None:
    path = spec("timed/handshake_timed")
    sem = PeriodicSemantics(Model(table(path)), parse_instance("Leader, Follower"))
    state = sem.initial()
    fired = []
    for _ in range(30):
        steps = [(lab, s2) for a in range(2) for lab, s2 in sem.periods(state, a)
                 if s2 != state]
        if not steps:
            break
        for lab, _ in steps:
            if any(s[0] == "timeout" for s in lab[4]):
                fired.append(lab)
                assert lab[2] is True          # only after a long wait
        state = steps[0][1]
    assert fired
