"""The incremental canonical form (:class:`picc.verify.state.Canon`) is the
plain :func:`picc.verify.state.canonical`, computed faster: the explorer finds
the same states, in the same order, with the same verdicts, either way."""

from __future__ import annotations

import pytest

from picc.verify.explore import Explorer, Options
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.run import properties_for
from picc.verify.state import Canon, canonical
from picc.verify.step import Semantics

from .helpers import LOCKED, PLATOON, ROOT, spec, table

ROBUST = f"{ROOT}/examples/platoon/robust.pi"

CASES = [
    (PLATOON, "Leader, Follower x2, Joiner@2, Joiner@3", frozenset()),      # distinct picks
    (PLATOON, "Leader, Follower x2, Joiner x2", frozenset()),               # open join rule
    (LOCKED, "Leader, Follower x2, Joiner@2, Joiner@3", frozenset()),
    (LOCKED, "Leader, Follower x2, Joiner@2 x2", frozenset()),
    (PLATOON, "Leader, Follower, Joiner", frozenset({"loss"})),
    (ROBUST, "Follower, Joiner", frozenset()),                               # join, leave, takeover
    (PLATOON, "Leader, Follower, Joiner", frozenset({"crash"})),
    (spec("handshake"), "Leader, Follower x2", frozenset()),
]


def _explore(path: str, instance: str, faults: frozenset[str], incremental: bool,
             symmetry: bool = True) -> tuple[Explorer, object]:
    t = table(path)
    inst = parse_instance(instance)
    model = Model(t)
    opts = Options(faults=faults, incremental=incremental, symmetry=symmetry,
                   por="crash" not in faults)
    sem = Semantics(model, inst, freeze_inert=True, faults=faults)
    ex = Explorer(model, sem, properties_for(model, inst, path, None, None, faults), opts)
    return ex, ex.run()


@pytest.mark.parametrize("path,instance,faults", CASES)
def test_same_states_in_the_same_order(path: str, instance: str, faults: frozenset[str]) -> None:
    _, fast = _explore(path, instance, faults, True)
    _, ref = _explore(path, instance, faults, False)
    assert fast.states == ref.states > 1
    assert fast.transitions == ref.transitions
    assert list(fast.store) == list(ref.store)
    assert fast.parents == ref.parents
    assert {k: v is None for k, v in fast.verdicts.items()} == \
        {k: v is None for k, v in ref.verdicts.items()}


@pytest.mark.parametrize("symmetry", [True, False])
def test_canon_equals_canonical_on_raw_successors(symmetry: bool) -> None:
    """Every successor of every state of two instances (raw: names not yet
    renamed, vehicles not yet reordered) gets the same canonical form both
    ways, and the same position for the vehicle that moved."""
    for path, instance in ((PLATOON, "Leader, Follower x2, Joiner x2"),
                           (LOCKED, "Leader, Follower x3, Joiner@2, Joiner@3")):
        ex, res = _explore(path, instance, frozenset(), True, symmetry)
        canon = Canon(ex.classes)
        keys: dict[tuple[int, ...], object] = {}
        checked = 0
        for s in res.store[:150]:
            for _, s2 in ex.sem.successors(s):
                for who in range(len(s2)):
                    m1, m2 = [who], [who]
                    key, c = canon(s2, m1)
                    assert c == canonical(s2, ex.classes, m2)
                    assert m1 == m2
                    # equal keys exactly for equal canonical forms
                    assert keys.setdefault(key, c) == c
                    checked += 1
        assert checked > 500
        if symmetry:
            assert ex.classes


@pytest.mark.parametrize("symmetry", [True, False])
def test_derive_equals_with_context(symmetry: bool) -> None:
    """:meth:`Canon.derive` (from the parent's context) gives every successor
    of every state the key, canonical form, moved position and context that
    :meth:`Canon.with_context` computes from scratch — also where two threads
    alike but for their names make a stored vehicle not its own canonical
    form (the open join rule: a joiner asking about two followers at once)."""
    checked = 0
    fallbacks = 0
    for path, instance in ((PLATOON, "Leader, Follower x2, Joiner x2"),
                           (LOCKED, "Leader, Follower x3, Joiner@2, Joiner@3"),
                           (PLATOON, "Leader, Follower, Joiner")):
        ex, res = _explore(path, instance, frozenset(), True, symmetry)
        canon = ex._canon_memo
        for s in res.store[:300]:
            # (not always s itself: canonicalising a canonical state may
            # change it where two threads are alike but for their names)
            pkey, parent, pctx = canon.with_context(s)
            for _, s2 in ex.sem.successors(parent):
                for who in range(len(s2)):
                    m1, m2 = [who], [who]
                    fresh = canon.with_context(s2, m2)
                    before = canon.fallbacks                # count derive's fallbacks
                    got = canon.derive(s2, parent, pkey, pctx, m1)
                    fallbacks += canon.fallbacks - before
                    assert got == fresh
                    assert m1 == m2
                    checked += 1
    assert checked > 2000
    assert fallbacks < checked / 4            # mostly the incremental path


@pytest.mark.parametrize("seed", range(4))
def test_signature_ranks_order_signatures_as_they_compare(seed: int) -> None:
    """The vehicles' order reads signatures by a number each (kept as new
    ones come, renumbered when two come too close): the numbers must order
    them as the signatures themselves compare, including after many come
    between the same two neighbours."""
    import random

    rng = random.Random(seed)
    canon = Canon()
    sigs: list[tuple[object, ...]] = [("Follower", rng.random(), (i,)) for i in range(5)]
    sigs += [("Joiner", rng.randrange(50), ("x",) * rng.randrange(3)) for _ in range(150)]
    sigs = list(dict.fromkeys(sigs))         # interned: one object per value
    rng.shuffle(sigs)
    # then each new one between the last and ("Follower", 0.5, ()): one gap
    # halved 70 times, past what a float's 52 bits can halve
    sigs += [("Follower", 0.5, ())] + [("Follower", 0.5, (), 2.0 ** -k) for k in range(70)]
    for s in sigs:
        canon._sig_rank(s)
    ranks = [canon._sig_rank(s) for s in sigs]
    assert sorted(range(len(sigs)), key=lambda i: ranks[i]) == sorted(
        range(len(sigs)), key=lambda i: sigs[i])
    assert len(set(ranks)) == len(sigs)
