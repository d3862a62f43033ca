"""The explorer's shortcuts give what the plain definitions give: a
vehicle-wise invariant tested once per interned vehicle, the eventually check
from per-state flags gathered during the search, the collector's threshold
set back after a run."""

from __future__ import annotations

import gc
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from picc.verify.explore import Explorer, Options, Reach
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


def _search_reach(n: int, pairs: list[tuple[int, int]], good: list[bool]) -> int | None:
    """A depth-first search over the graph from state 0 as the explorer's
    loop makes it (states numbered as they are found, their flags appended
    then, Reach told of each state found, each edge to a state found before
    and each state done); the first state that reaches no good one, in the
    search's numbering, mapped back to the graph's."""
    succ: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs:
        succ[i].append(j)
    index = {0: 0}
    names = [0]
    flags = bytearray([1 if good[0] else 0])
    reach = Reach([flags])
    reach.discover(0)
    stack = [(0, 0)]
    while stack:
        v, pos = stack[-1]
        k = index[v]
        if pos >= len(succ[v]):
            stack.pop()
            reach.finish(k, index[stack[-1][0]] if stack else -1)
            continue
        stack[-1] = (v, pos + 1)
        w = succ[v][pos]
        if w not in index:
            index[w] = len(names)
            names.append(w)
            flags.append(1 if good[w] else 0)
            reach.discover(index[w])
            stack.append((w, 0))
        elif index[w] != k:
            reach.edge(k, index[w])
    bad = flags.find(0)
    return names[bad] if bad >= 0 else None


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 40).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n),
    st.lists(st.booleans(), min_size=n, max_size=n))))
def test_reach_is_backward_reachability(case: tuple[int, list[tuple[int, int]], list[bool]]
                                        ) -> None:
    """On random graphs (cycles, self-loops, states unreachable from 0 left
    out): the states Reach leaves unflagged are those from which no good
    state is reachable, and the first of them in the search's order is the
    one it reports."""
    n, pairs, good = case
    # the part of the graph the search sees: what is reachable from state 0
    seen, todo = {0}, [0]
    while todo:
        v = todo.pop()
        for i, j in pairs:
            if i == v and j not in seen:
                seen.add(j)
                todo.append(j)
    got = _search_reach(n, pairs, good)
    sub = [(i, j) for i, j in pairs if i in seen]
    ok = _naive_reach(n, sub, good)
    if got is None:
        assert all(ok[v] for v in seen)
    else:
        assert got in seen and not ok[got]
        # every state found before it in the search reaches a good one
        assert _first_bad_in_search_order(n, pairs, ok) == got


def _naive_reach(n: int, pairs: list[tuple[int, int]], good: list[bool]) -> list[bool]:
    ok = list(good)
    changed = True
    while changed:
        changed = False
        for i, j in pairs:
            if ok[j] and not ok[i]:
                ok[i] = changed = True
    return ok


def _first_bad_in_search_order(n: int, pairs: list[tuple[int, int]], ok: list[bool]) -> int:
    succ: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs:
        succ[i].append(j)
    order, stack, seen = [0], [(0, 0)], {0}
    while stack:
        v, pos = stack[-1]
        if pos >= len(succ[v]):
            stack.pop()
            continue
        stack[-1] = (v, pos + 1)
        w = succ[v][pos]
        if w not in seen:
            seen.add(w)
            order.append(w)
            stack.append((w, 0))
    return next(v for v in order if not ok[v])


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
