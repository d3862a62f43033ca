"""Properties of whole runs: the outcome does not depend on the order the
vehicles step in within a period, and random platoons all complete their joins."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from picc.runtime import Offer, Taken, Vid

from .join import Scenario
from .tables import platoon


def _per_vehicle(s: Scenario) -> dict[int, list[str]]:
    out: dict[int, list[str]] = {}
    for e in s.events():
        out.setdefault(e.vehicle, []).append(str(e))
    return out


def test_step_order_within_a_period_does_not_matter():
    spec = [(1, "Leader", None), (2, "Follower", 1), (3, "Follower", 2), (4, "Joiner", None)]
    a = Scenario(platoon(), spec, {4: 3})
    b = Scenario(platoon(), list(reversed(spec)), {4: 3})
    a.run(40)
    b.run(40)
    assert _per_vehicle(a) == _per_vehicle(b)
    assert b.by_addr[4].role == "Follower"


@settings(max_examples=15, deadline=None)
@given(st.data())
def test_random_platoons_complete_every_join(data):
    n_f = data.draw(st.integers(1, 4), label="followers")
    n_j = data.draw(st.integers(1, min(2, n_f)), label="joiners")
    followers = list(range(2, 2 + n_f))
    joiners = list(range(2 + n_f, 2 + n_f + n_j))
    chosen = data.draw(st.permutations(followers), label="choices")[:n_j]
    spec = [(1, "Leader", None)] + [(f, "Follower", f - 1) for f in followers] + \
        [(j, "Joiner", None) for j in joiners]
    order = data.draw(st.permutations(spec), label="step order")
    s = Scenario(platoon(), list(order), dict(zip(joiners, chosen)))
    s.run(70)
    v = s.by_addr
    for j, f in zip(joiners, chosen):
        assert v[j].role == "Follower", (j, f)
        assert v[f].leader == Vid(j) and v[j].leader == Vid(f - 1)
    for f in followers:
        if f not in chosen:
            assert v[f].leader == Vid(f - 1)
    # every offer taken exactly once, by its destination; no Taken without an offer
    offers = {(m.src, m.seq): m.dst for _, m in s.net.log if isinstance(m, Offer)}
    takens = [(m.dst, m.seq, m.src) for _, m in s.net.log if isinstance(m, Taken)]
    assert len(takens) == len(set(takens)) == len(offers)
    assert all(offers[(dst, seq)] == src for dst, seq, src in takens)
    assert all(x.stats.dropped_signals == 0 and x.stats.misrouted == 0 for x in s.vehicles)
