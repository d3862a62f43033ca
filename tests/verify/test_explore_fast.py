"""The explorer's shortcuts give what the plain definitions give: a
vehicle-wise invariant tested once per interned vehicle, the eventually check
from per-state flags gathered during the search, the collector's threshold
set back after a run."""

from __future__ import annotations

import gc
import random
from array import array

from hypothesis import given, settings
from hypothesis import strategies as st

from picc.verify.explore import Explorer, Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.run import properties_for
from picc.verify.step import Semantics

from .helpers import PLATOON, spec, table


def _explorer(path: str, instance: str, faults: frozenset[str] = frozenset(),
              only: list[str] | None = None) -> Explorer:
    t = table(path)
    inst = parse_instance(instance)
    model = Model(t)
    sem = Semantics(model, inst, freeze_inert=True, faults=faults)
    props = properties_for(model, inst, path, None, only, faults)
    return Explorer(model, sem, props, Options(faults=faults))


def _check_vehicle_wise(ex: Explorer, name: str) -> None:
    res = ex.run()
    p = next(p for p in ex.props if p.name == name)
    assert p.vpred is not None and p.pred is not None
    states = list(res.store)
    keys = [res.store.key(k) for k in range(len(states))]  # type: ignore[attr-defined]
    plain = [bool(p.pred(s)) for s in states]
    assert False in plain                 # the instance violates it
    # the search reports the first state (in search order) where it fails
    v = res.verdicts[name]
    assert v is not None and v.state == plain.index(False)
    # asked afresh, in any order, every state gets the plain predicate's answer
    order = list(range(len(states)))
    random.Random(7).shuffle(order)
    ex._vholds.clear()
    assert [ex._holds(p, states[k], keys[k]) for k in order] == [plain[k] for k in order]


def test_exclusive_cooperation_per_vehicle_is_the_plain_predicate() -> None:
    # the paper's flaw: two joiners share a follower
    _check_vehicle_wise(_explorer(PLATOON, "Leader, Follower x2, Joiner@2 x2",
                                  only=["exclusive_cooperation"]), "exclusive_cooperation")


def test_no_stuck_thread_per_vehicle_is_the_plain_predicate() -> None:
    # a lost offer leaves its thread waiting for ever
    _check_vehicle_wise(_explorer(spec("handshake"), "Leader, Follower", frozenset({"loss"}),
                                  only=["no_stuck_thread"]), "no_stuck_thread")


def _naive_ag_ef(n: int, pairs: list[tuple[int, int]], good: list[bool]) -> int | None:
    ok = list(good)
    changed = True
    while changed:
        changed = False
        for i, j in pairs:
            if ok[j] and not ok[i]:
                ok[i] = changed = True
    return next((i for i in range(n) if not ok[i]), None)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 40).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n),
    st.lists(st.booleans(), min_size=n, max_size=n))))
def test_ag_ef_is_backward_reachability(case: tuple[int, list[tuple[int, int]], list[bool]]
                                        ) -> None:
    n, pairs, good = case
    edges = array("I", [x for e in pairs for x in e])
    flags = bytearray(1 if g else 0 for g in good)
    assert Explorer._ag_ef(n, edges, flags) == _naive_ag_ef(n, pairs, good)
    assert flags == bytearray(1 if g else 0 for g in good)     # left as it was


def test_joiners_become_followers_fails_at_a_state_where_a_joiner_is_no_follower() -> None:
    # the paper's flaw: a joiner waits for ever, so from some state on no
    # state where every joiner is a follower can be reached
    ex = _explorer(PLATOON, "Leader, Follower x2, Joiner@2 x2", only=["joiners_become_followers"])
    res = ex.run()
    v = res.verdicts["joiners_become_followers"]
    assert res.complete and v is not None
    p = next(p for p in ex.props if p.name == "joiners_become_followers")
    assert p.pred is not None and not p.pred(res.store[v.state])


def test_the_collectors_threshold_is_set_back() -> None:
    before = gc.get_threshold()
    ex = _explorer(spec("handshake"), "Leader, Follower x2")
    ex.run()
    assert gc.get_threshold() == before
