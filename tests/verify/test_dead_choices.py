"""Dead choices (picc/verify/deadwait.py): a thread at a choice whose message
branches no other thread can ever take part in takes its timeout alone.
The exploration with it gives the verdicts of the exploration without it
and of the full one (no partial-order reduction at all) -- on the timed
corpus under every fault, on specs built so that the offer only *looks*
dead (its taker holds the channel but receives later, or will be handed it),
on generated specs and on the robust protocol -- and is smaller where the
protocol has stale offers."""

from __future__ import annotations

import glob
import os

import pytest

from picc.verify.deadwait import DeadChoices
from picc.verify.explore import Options
from picc.verify.instance import assume_never, parse_instance
from picc.verify.model import Model
from picc.verify.run import Report, properties_for, run_verify
from picc.verify.state import SERV, THREADS, GState
from picc.verify.step import Semantics

from .helpers import PLATOON, ROOT, SPECS, corpus_instance, generated_specs, spec, table

ROBUST = os.path.join(ROOT, "examples", "platoon", "robust.pi")
TIMED_SPECS = sorted(glob.glob(os.path.join(SPECS, "timed", "*.pi")))
FAULTS = [frozenset(), frozenset({"loss"}), frozenset({"crash"}), frozenset({"loss", "crash"})]
FAULT_IDS = ["none", "loss", "crash", "loss,crash"]


def _run(path: str, instance: str, faults: frozenset[str], *, dead: bool = True,
         por: bool = True, never: str = "") -> Report:
    t = table(path)
    inst = parse_instance(instance)
    if never:
        inst = assume_never(inst, t, never)
    props = properties_for(Model(t), inst, path, None, None, faults)
    return run_verify(t, inst, props, Options(faults=faults, por=por, dead_choices=dead), path)


def _verdicts(r: Report) -> dict[str, bool | None]:
    assert r.result.complete
    return {v.name: v.holds for v in r.verdicts}


def _agree(path: str, instance: str, faults: frozenset[str], *, full: bool = True,
           never: str = "") -> tuple[int, int, dict[str, bool | None]]:
    """Verdicts with and without dead choices (and without any reduction when
    ``full``) are the same; the states of both reduced explorations."""
    on = _run(path, instance, faults, never=never)
    off = _run(path, instance, faults, dead=False, never=never)
    assert _verdicts(on) == _verdicts(off), (path, instance, sorted(faults))
    if full:
        nopor = _run(path, instance, faults, por=False, never=never)
        assert _verdicts(on) == _verdicts(nopor), (path, instance, sorted(faults))
    return on.result.states, off.result.states, _verdicts(on)


def _instance(path: str) -> str:
    return corpus_instance(path)


@pytest.mark.parametrize("faults", FAULTS, ids=FAULT_IDS)
@pytest.mark.parametrize("path", TIMED_SPECS, ids=[os.path.basename(p) for p in TIMED_SPECS])
def test_dead_choices_keep_every_verdict_on_the_timed_corpus(path: str,
                                                             faults: frozenset[str]) -> None:
    # (not always fewer states: other ample sets visit other intermediate states)
    _agree(path, _instance(path), faults)


@pytest.mark.parametrize("name", ["lateinput", "passon"])
@pytest.mark.parametrize("faults", FAULTS, ids=FAULT_IDS)
def test_an_offer_its_taker_will_answer_later_is_not_dead(name: str,
                                                          faults: frozenset[str]) -> None:
    # the taker holds the channel but receives on it only after a broadcast
    # (lateinput), or is handed it by a holder that passes it on (passon):
    # the deadlock after the offer is taken must still be found
    _, _, got = _agree(spec(f"dead/{name}"), "Leader, Follower", faults)
    assert got["no_deadlock"] is False


@pytest.mark.parametrize("faults", [frozenset(), frozenset({"loss", "crash"})],
                         ids=["none", "loss,crash"])
def test_generated_specs_agree_with_and_without_dead_choices(faults: frozenset[str],
                                                             tmp_path: object) -> None:
    compared = reduced = 0
    for path, g in generated_specs(tmp_path, range(40), depth=3, size=5, faults=False):
        on, off, _ = _agree(path, g.instance, faults)
        compared += 1
        reduced += on < off
    assert compared >= 30 and reduced >= 1


def test_the_papers_protocol_still_fails_under_loss() -> None:
    # (its waits have no timeouts: no choice of it is ever dead)
    on, off, got = _agree(PLATOON, "Leader, Follower, Joiner", frozenset({"loss"}))
    assert on == off
    assert got["no_stuck_thread"] is False and got["no_deadlock"] is False


@pytest.mark.parametrize("instance,faults,never", [
    ("Follower, Joiner", frozenset({"loss", "crash"}), ""),
    ("Leader, Follower", frozenset({"loss", "crash"}), ""),
    ("Leader, Follower, Joiner", frozenset({"loss", "crash"}), "leave_wanted"),
])
def test_the_robust_protocol_keeps_its_verdicts_in_fewer_states(
        instance: str, faults: frozenset[str], never: str) -> None:
    on, off, got = _agree(ROBUST, instance, faults, full=False, never=never)
    required = ("no_deadlock", "exclusive_cooperation", "no_orphan_message", "no_stuck_thread")
    assert all(got[p] for p in required)
    if "Joiner" in instance:
        # the join's stale answers and sessions: 20,700 -> 14,966 states
        # (Follower, Joiner) and 45,266 -> 18,532 (Leader, Follower, Joiner)
        assert on * 4 < off * 3, (on, off)


# ---------------------------------------------------------------- the test itself

def _reachable(path: str, instance: str) -> tuple[Semantics, list[GState]]:
    """The states the exploration without dead choices stores (canonical)."""
    t = table(path)
    inst = parse_instance(instance)
    sem = Semantics(Model(t), inst, freeze_inert=True)
    r = _run(path, instance, frozenset(), dead=False)
    return sem, list(r.result.store)


def _at(sem: Semantics, s: GState, name: str) -> list[tuple[int, int, tuple]]:
    return [(a, i, t) for a, v in enumerate(s) for i, t in enumerate(v[THREADS])
            if sem.m.behaviors[t[0]].states[t[1]].name == name]


def test_a_follower_offer_is_dead_once_the_joiner_no_longer_listens() -> None:
    # robust.pi's Answer: 'x<port, id> . 0 + after(3.0) . 0 -- dead exactly
    # when no thread of the joiner holds x where it may still receive on it
    sem, states = _reachable(ROBUST, "Follower, Joiner")
    dc = DeadChoices(sem.m)
    listens = 0
    dead = live = 0
    for s in states:
        for a, i, t in _at(sem, s, "Answer"):
            x = t[2][0]
            joiner_listens = any(
                k < len(u[2]) and u[2][k] == x
                for u in s[1 - a][THREADS] for k in dc.listens[u[0]][u[1]])
            listens += joiner_listens
            assert dc.dead(s, a, i, t) == (not joiner_listens
                                           and not any(x in sv[2] for sv in s[1 - a][SERV]))
            dead += dc.dead(s, a, i, t)
            live += not dc.dead(s, a, i, t)
    assert dead and live and listens


def test_a_choice_with_a_broadcast_or_signal_input_is_never_dead() -> None:
    dc = DeadChoices(Model(table(ROBUST)))
    sts = table(ROBUST).behaviors
    names = {(b, st.name): i for b, bt in sts.items() for i, st in enumerate(bt.states)}
    # Member: r(x, who) . ... + leader_lost . ... + leave_wanted . ...
    assert dc.choices["Follower"][names[("Follower", "Member")]] is None
    # Aligned(y): align_done . Wait(y) + after(20.0) . Abort
    assert dc.choices["Joiner"][names[("Joiner", "Aligned")]] is None
    # Answer and Hear are choices of a message and a timeout
    assert dc.choices["Follower"][names[("Follower", "Answer")]] is not None
    assert dc.choices["Joiner"][names[("Joiner", "Hear1")]] is not None


def test_a_name_in_a_pending_request_keeps_a_choice_alive() -> None:
    # a dead offer on x comes alive when a pending service request names x
    # (as an argument, or as the reply the environment will answer on)
    sem, states = _reachable(ROBUST, "Follower, Joiner")
    dc = DeadChoices(sem.m)
    s, a, i, t = next((s, a, i, t) for s in states for a, i, t in _at(sem, s, "Answer")
                      if dc.dead(s, a, i, t))
    x = t[2][0]
    other = list(s[1 - a])
    for req in (("join_ok", None, (x,)), ("join_ok", x, ())):
        other[SERV] = s[1 - a][SERV] + (req,)
        s2 = tuple(tuple(other) if d == 1 - a else v for d, v in enumerate(s))
        assert not dc.dead(s2, a, i, t), req
