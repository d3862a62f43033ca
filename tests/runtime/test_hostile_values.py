"""Values that do not fit their use, sent to a Leader, a Follower and a Joiner
at every period of a join: never an exception, always counted, and the join
still completes (docs/semantics.md, "Values that do not fit")."""

from __future__ import annotations

import pytest

from picc.runtime import Broadcast, MemoryTransport, Offer, Vid
from picc.runtime.kinds import fits, receive_kinds
from picc.runtime.values import Chan

from .join import Scenario
from .lowered import lowered_platoon

SPOOF = 99
# what a hostile or broken peer puts where a value belongs
POOL = [
    (Vid(5),),                          # a vehicle id
    (True,),                            # a boolean
    (Chan(SPOOF, 1),),                  # a channel
    (),                                 # no value
    (Vid(5), True),                     # two values
    (Chan(SPOOF, 2), Vid(5), True),     # three values
]


def _waiting(v, kinds):
    """(channel, kinds) of every input a thread of ``v`` waits at now."""
    from picc.runtime.ir import Recv, Select

    out = []
    for t in v.threads:
        op = t.state.op
        branches = op.branches if isinstance(op, Select) else (t.pc,)
        for b in branches:
            bop = t.states[b].op
            if isinstance(bop, Recv) and isinstance(t.frame[bop.chan], Chan):
                out.append((t.frame[bop.chan], kinds[(t.behavior, b)]))
    return out


def _join(inject: bool) -> tuple[Scenario, dict[int, int]]:
    """The paper's one-joiner join; with ``inject``, before every period every
    waiting input of every vehicle is offered each payload that no input of its
    behavior could take (so that a payload refused now cannot fit a later input
    on the same channel), and every broadcast payload ``!r(x)`` cannot take."""
    program = lowered_platoon()
    kinds = receive_kinds(program)
    used: dict[str, set[tuple[str, ...]]] = {}
    for (b, _), k in kinds.items():
        used.setdefault(b, set()).add(k)
    sc = Scenario(program, [(1, "Leader", None), (2, "Follower", 1), (3, "Joiner", None)],
                  {3: 2})
    spoof = sc.net.endpoint(SPOOF)
    seq = 0
    sent = {1: 0, 2: 0, 3: 0}
    for _ in range(80):
        if inject:
            now = sc.k * 0.1
            for payload in POOL:
                if not fits(("chan",), payload):           # what !r(x) cannot take
                    spoof.send(Broadcast(SPOOF, payload), now)
            for v in sc.vehicles:
                for c, _ in _waiting(v, kinds):
                    for payload in POOL:
                        if not any(fits(k, payload) for k in used[v.role]):
                            seq += 1
                            spoof.send(Offer(SPOOF, v.address, seq, c, payload), now)
                            sent[v.address] += 1
            spoof.poll(now)
        sc.step()
    return sc, sent


def test_receive_kinds_of_the_platoon_protocol() -> None:
    kinds = receive_kinds(lowered_platoon())
    by_state = {(b, lowered_platoon().behaviors[b].states[i].name): k
                for (b, i), k in kinds.items()}
    assert by_state[("Follower", "Cooperate.1")] == ("chan",)       # !r(x): 'x<y>
    assert by_state[("Follower", "Rcv_Ldr")] == ("vehicle",)        # y(nldr): 'set_ldr<nldr>
    assert by_state[("Follower", "Ident.2")] == ("bool",)           # y(flag): flag:[True => ...]
    assert by_state[("Joiner", "Listen")] == ("chan",)              # x(y): y(id)
    assert by_state[("Joiner", "Listen.1")] == ("vehicle",)         # y(id): 'join_ok<z, id>
    assert by_state[("Joiner", "Rcv_Ldr")] == ("vehicle",)          # y(ldr): 'set_ldr<ldr>


@pytest.mark.parametrize("kinds, values, ok", [
    (("chan",), (Chan(1, 1),), True),
    (("chan",), (Vid(1),), False),
    (("vehicle",), (True,), False),
    (("vehicle",), (Vid(2),), True),
    (("bool",), (Vid(2),), False),
    (("",), (Vid(2),), True),
    (("", ""), (True,), False),
    ((), (True,), False),
    ((), (), True),
])
def test_fits(kinds, values, ok) -> None:
    assert fits(kinds, values) is ok


def test_hostile_values_at_every_step_of_a_join_are_dropped_and_counted() -> None:
    clean, _ = _join(False)
    sc, sent = _join(True)                  # raises nothing, at any period
    f, j = sc.by_addr[2], sc.by_addr[3]
    # the join went exactly as without the hostile frames
    assert j.role == "Follower" and j.leader == Vid(1) and f.leader == Vid(3)
    assert [(v.role, v.leader, v.mode) for v in sc.vehicles] == \
           [(v.role, v.leader, v.mode) for v in clean.vehicles]
    for v in sc.vehicles:
        st = v.stats
        assert st.bad_values == 0            # nothing reached a use it does not fit
    # every message is accounted for: the follower's !r(x) refused each bad
    # broadcast; each offer was refused where it was read, or waits unread
    per_period = sum(1 for p in POOL if not fits(("chan",), p))
    bad_bcasts = 80 * per_period
    assert sent[2] >= 10 and sent[3] >= 10
    unread = {v.address: sum(len(q) for q in v._offers.values()) for v in sc.vehicles}
    # none is taken; those of the first period arrive before !r(x) is set up
    # (lost unread), every later one is refused by it
    assert f.stats.broadcasts_lost == bad_bcasts
    assert f.stats.rejected == bad_bcasts - per_period + sent[2] - unread[2]
    # the joiner refused every offer it read; once a follower, its own !r(x)
    # refuses the broadcasts too
    refused_bcasts = j.stats.rejected - (sent[3] - unread[3])
    assert 0 < refused_bcasts <= j.stats.broadcasts_lost <= bad_bcasts
    assert f.stats.rejected > bad_bcasts and j.stats.rejected > 0
    # the leader listens to no broadcast: every one is counted lost


def test_a_flood_of_offers_nobody_reads_is_bounded() -> None:
    from picc.runtime.engine import MAX_PENDING_OFFERS

    sc = Scenario(lowered_platoon(), [(1, "Leader", None)], {})
    spoof = sc.net.endpoint(SPOOF)
    for k in range(5):
        for n in range(1000):
            spoof.send(Offer(SPOOF, 1, k * 1000 + n, Chan(SPOOF, n), (True,)), k * 0.1)
        sc.step()
    leader = sc.by_addr[1]
    assert leader.stats.offers_overflow == 5000 - MAX_PENDING_OFFERS
    assert sum(len(q) for q in leader._offers.values()) == MAX_PENDING_OFFERS


@pytest.mark.parametrize("victim, state, payload", [
    (3, "Listen", (Vid(5),)),           # a vehicle id where the follower's channel belongs
    (3, "Listen", (True,)),
    (3, "Listen.1", (True,)),           # a boolean where the follower's id belongs
    (3, "Listen.1", (Chan(SPOOF, 7),)),
    (3, "Check.2", (Vid(5),)),          # the join service's answer: a vehicle, not a boolean
    (3, "Rcv_Ldr", (True,)),            # the new leader: a boolean, not a vehicle
    (3, "Wait.2", (True,)),             # an object where none belongs
    (2, "Ident.2", (Vid(5),)),          # the joiner's answer: a vehicle, not a boolean
    (2, "Rcv_Ldr", (True,)),
    (2, "Rcv_Ldr", (Vid(5), Vid(6))),
    (2, "Wait", (Vid(5),)),
])
def test_a_value_of_the_wrong_kind_at_each_input_is_refused(victim, state, payload) -> None:
    """At the moment ``victim`` waits at ``state``, an offer of ``payload`` on its
    channel, claiming to come from the real peer, arrives first: it is refused
    and counted, the real message after it is taken, and the join completes."""
    sc = Scenario(lowered_platoon(), [(1, "Leader", None), (2, "Follower", 1), (3, "Joiner", None)],
                  {3: 2})
    spoof = sc.net.endpoint(SPOOF)
    peer = 2 if victim == 3 else 3
    hit = False
    for _ in range(80):
        v = sc.by_addr[victim]
        for t in v.threads:
            at, frame = t.state, t.frame
            if t.rep is not None:                   # a replication: its guard's input
                at, frame = t.rep[1][t.rep[2]], t.rep[3]
            if not hit and at.name == state and hasattr(at.op, "chan"):
                hit = True
                before = v.stats.rejected
                # sent "earlier" than this period so that it is taken in first
                spoof.send(Offer(peer, victim, 50_000, frame[at.op.chan], payload),
                           sc.k * 0.1 - 0.05)
        sc.step()
    assert hit, f"vehicle {victim} never waited at {state}"
    assert sc.by_addr[victim].stats.rejected >= before + 1
    assert sc.by_addr[2].leader == Vid(3) and sc.by_addr[3].role == "Follower"
    assert sc.by_addr[3].leader == Vid(1)
    assert all(v.stats.bad_values == 0 for v in sc.vehicles)


def test_offers_of_the_wrong_kind_leave_the_reply_channel_open() -> None:
    # a follower waits on y(nldr) for a vehicle; a boolean offered there first is
    # dropped, and the real answer after it is taken
    sc = Scenario(lowered_platoon(), [(1, "Leader", None), (2, "Follower", 1), (3, "Joiner", None)],
                  {3: 2})
    net: MemoryTransport = sc.net
    spoof = net.endpoint(SPOOF)
    seen_wait = False
    for _ in range(80):
        f = sc.by_addr[2]
        for t in f.threads:
            if t.state.name == "Rcv_Ldr" and not seen_wait:
                seen_wait = True
                y = t.frame[0]
                spoof.send(Offer(3, 2, 10_000, y, (True,)), sc.k * 0.1)   # forged source too
        sc.step()
    assert seen_wait
    assert sc.by_addr[2].stats.rejected >= 1
    assert sc.by_addr[2].leader == Vid(3) and sc.by_addr[3].role == "Follower"
