"""The partial-order reduction's analysis of what a vehicle's threads may do
before a candidate step (picc/verify/por.py): a thread queued behind a lock
its holder keeps cannot interfere; once it holds the lock, it can."""

from __future__ import annotations

from picc.runtime.ir import Select, Send
from picc.runtime.values import Chan
from picc.verify.explore import Explorer, Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.por import private_names
from picc.verify.run import properties_for
from picc.verify.state import SERV, THREADS, GState
from picc.verify.step import Semantics

from .helpers import LOCKED, PLATOON, spec, table, verdicts, verify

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


def test_the_explorers_vehicle_facts_agree_with_the_direct_analysis() -> None:
    """The explorer answers the reduction's questions about names (private
    names, holders of a name, outputs that are synchronisation candidates,
    whether a broadcast may still come) from per-vehicle facts it
    remembers; on every state of instances with locks, sessions, service
    requests and broadcasts they are what a look at the whole state gives."""
    checked = 0
    for path, instance in ((LOCKED, "Leader, Follower x2, Joiner@2, Joiner@3"),
                           (PLATOON, "Leader, Follower x2, Joiner x2"), (GATED, "Leader")):
        t = table(path)
        inst = parse_instance(instance)
        model = Model(t)
        sem = Semantics(model, inst, freeze_inert=True)
        ex = Explorer(model, sem, properties_for(model, inst, path, None, None), Options())
        res = ex.run()
        for s in res.store[:400]:
            held = [c for w in s for u in w[THREADS] for c in u[2] if type(c) is Chan]
            for a in range(len(s)):
                assert ex.private_names(s, a) == private_names(model, s, a)
            for c in set(held):
                assert ex.holders(s, c) == sum(1 for w in s for u in w[THREADS] if c in u[2])
                at_choice = any(c in u[2] and isinstance(sem.ops[u[0]][u[1]], Select)
                                for w in s for u in w[THREADS])
                in_request = any(sv[1] == c or c in sv[2] for w in s for sv in w[SERV])
                for a, w in enumerate(s):
                    for i, u in enumerate(w[THREADS]):
                        op = sem.ops[u[0]][u[1]]
                        if isinstance(op, Send) and u[2][op.chan] == c:
                            assert ex.sync_candidate(s, a, i, u) == (
                                not at_choice and not in_request)
                            checked += 1
            assert ex._bcast_possible(s) == any(
                model.bcasts[u[0]][u[1]] and not sem.frozen(u) for w in s for u in w[THREADS])
    assert checked > 200


def test_a_thread_behind_a_delay_may_still_become_a_partner() -> None:
    # the look-ahead passes a delay: the delayed thread may come to input on
    # `a`, so the synchronisation of the first two threads is no ample set
    path = spec("timed/delayed_partner")
    t = table(path)
    inst = parse_instance("Leader")
    model = Model(t)
    sem = Semantics(model, inst, freeze_inert=True)
    ex = Explorer(model, sem, properties_for(model, inst, path, None, None), Options())
    s = sem.initial()
    ops = [type(model.behaviors[b].states[st].op).__name__ for b, st, _ in s[0][THREADS]]
    assert sorted(ops) == ["After", "Recv", "Send"]
    partners = frozenset(i for i, op in enumerate(ops) if op != "After")
    _, names = ex.future.may_do(s, 0, partners, True, False, sem.frozen)
    assert len(names) == 1            # the delayed thread comes to wait on `a`
    red = verify(path, "Leader")
    full = verify(path, "Leader", symmetry=False, por=False)
    assert verdicts(red) == verdicts(full)
    assert verdicts(red)["no_orphan_message"] is False    # 'a to the delayed thread: 'g waits
