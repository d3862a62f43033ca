"""The periodic schedule (``picc verify --schedule periodic``): a step is one
control period of one vehicle as the runtime computes it, so that every
counterexample replays on the generated controllers with the same events."""

from __future__ import annotations

import glob
import os
from functools import cache

import pytest

from picc.verify.explore import Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.periodic import PeriodicSemantics, flatten
from picc.verify.replay import replay_periodic
from picc.verify.run import Report, properties_for, run_verify

from .helpers import PLATOON, SPECS, spec, table, verify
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
         ("timed/giveup", "Leader, Follower"), ("timed/retry", "Leader, Follower"),
         ("timed/beacon", "Leader, Follower"), ("timed/bchoice_timeout", "Leader, Follower"),
         ("timed/delayed_partner", "Leader"), ("timed/hostile", "Leader, Follower"),
         ("timed/loopwait_timed", "Leader"), ("timed/tailcopy", "Leader"),
         ("timed/beacon_drive", "Leader, Follower"),
         ("timed/serialserver", "Leader, Follower x2"), ("timed/serialescape", "Leader, Follower"),
         ("timed/stale_answer", "Leader"), ("timed/stale_answer_fixed", "Leader"),
         ("timed/open_on_leave", "Leader, Follower"),
         ("timed/shut_on_leave", "Leader, Follower"),
         # a period of inert steps that made a timer due is not the run's end
         ("timed/callwait", "Leader")]


def test_the_periodic_corpus_covers_every_timed_spec() -> None:
    named = {spec(n) for n, _ in TIMED}
    assert set(glob.glob(os.path.join(SPECS, "timed", "*.pi"))) <= named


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


# Where the periodic schedule and the interleaving one must agree on every
# property: the terminal states (docs/verifier.md, Properties).  Each spec is a
# loop beside a thread that waits for ever; whether the loop counts as going on
# decides no_deadlock.
AGREE = [
    # an inert loop that takes several periods (a delay ends a period): its
    # periods are stuttering, the state is terminal (the missed deadlock)
    ("timed/loopwait_timed", "Leader", False),
    ("loopwait", "Leader", False),
    ("""behavior Leader {
    Leader = Beat || r(x) . 'drive
    Beat   = 'drive . after(0.5) . 'keep_dist . after(0.2) . (Beat || 0)
}""", "Leader", False),
    # a loop that does work (broadcasts) and is back at its state after one
    # period: it goes on, as its single steps do for the interleaving search
    ("timed/beacon", "Leader", True),
    ("""behavior Leader {
    Leader = (new c)(Beat(c) || c . 'drive)
    Beat(c) = 'b<c> . Beat(c)
}""", "Leader", True),
    ("""behavior Leader {
    Leader = (new c)(Beat(c) || c . 'drive)
    Beat(c) = 'b<c> . after(0.5) . Beat(c)
}""", "Leader", True),
]


@pytest.mark.parametrize("text,inst,alive", AGREE, ids=[f"agree{k}" for k in range(len(AGREE))])
def test_loops_beside_a_waiting_thread_count_alike_under_both_schedules(
        tmp_path, text: str, inst: str, alive: bool) -> None:
    if "\n" in text:
        path = str(tmp_path / "loop.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    else:
        path = spec(text)
    every = verify(path, inst)
    report = periodic(path, inst)
    assert report.result.complete
    got = {v.name: v.holds for v in report.verdicts}
    assert got == {v.name: v.holds for v in every.verdicts}
    assert got["no_deadlock"] is alive
    if "no_stuck_thread" in got:
        assert got["no_stuck_thread"] is alive
    for v in report.verdicts:
        if v.holds is False:
            rp = replay_periodic(table(path), parse_instance(inst), v.labels)
            assert rp.same, (v.name, rp.divergence)


@pytest.mark.parametrize("name", ["dropped", "race"])
def test_a_signal_dropped_in_a_first_period_is_an_orphan(name: str) -> None:
    # the vehicles' first periods make the initial state: a signal their
    # automaton drops there is no step the explorer sees, and was missed
    path = spec(name)
    v = periodic(path, "Leader", ("no_orphan_message",)).verdicts[0]
    assert v.holds is False
    assert "`align_start`" in v.reason and "first period" in v.reason
    assert [lab[0] for lab in v.labels] == ["period"]       # the first period alone
    rp = replay_periodic(table(path), parse_instance("Leader"), v.labels)
    assert rp.same, rp.divergence


# generated specs (picc.verify.gen, seeds of RandomChooser) on which the two
# schedules disagreed: a command loop with a delay beside a waiting thread
# (16, 80, 105, 136: the periodic schedule missed the deadlock) and a timed
# replication ticking in place beside one (212: it reported a deadlock)
@pytest.mark.parametrize("seed", [16, 80, 105, 136, 212])
def test_generated_loops_count_alike_under_both_schedules(tmp_path, seed: int) -> None:
    from picc.verify.gen import RandomChooser, generate
    g = generate(RandomChooser(seed))
    assert not g.faults
    path = str(tmp_path / f"g{seed}.pi")
    with open(path, "w", encoding="utf-8") as f:
        f.write(g.text)
    every = {v.name: v.holds for v in verify(path, g.instance).verdicts}
    got = {v.name: v.holds for v in periodic(path, g.instance).verdicts}
    if seed == 212:
        # the followers' first branch (the runtime's choice) leads to the ticking
        # replication, so nothing is terminal; the interleaving search also
        # takes the timeout branch, which deadlocks
        assert every["no_deadlock"] is False and got["no_deadlock"] is True
    else:
        assert got["no_deadlock"] is every["no_deadlock"] is False
