"""Generated Leader, Follower and Joiner controllers (the example compiled)
run over picc.runtime's MemoryTransport with a scripted low level."""

from __future__ import annotations

from picc.runtime import Chan, Vid


def test_one_join_exchanges_the_papers_messages_in_order(road) -> None:
    r = road({1: ("Leader", None), 2: ("Follower", 1), 3: ("Joiner", None)}, choice={3: 2})
    r.run(40)
    msgs = r.messages()
    kinds = [(k, src, dst) for k, src, dst, _ in msgs]
    assert kinds == [
        ("bcast", 3, None),     # 'b<x>: the joiner's channel x
        ("send", 2, 3),         # 'x<y>: the follower's private channel y
        ("send", 2, 3),         # 'y<id>: the follower's id
        ("send", 3, 2),         # 'y<ok>: the flag
        ("send", 2, 3),         # 'y<ldr>: the platoon's leader
        ("send", 3, 2),         # 'y<id>: the new leader (the joiner itself)
        ("send", 2, 3),         # 'y: space made
        ("send", 3, 2),         # 'y: merge done
    ]
    x = msgs[0][3][0]
    y = msgs[1][3][0]
    assert isinstance(x, Chan) and x.owner == 3
    assert isinstance(y, Chan) and y.owner == 2
    assert [m[3] for m in msgs[2:]] == [(Vid(2),), (True,), (Vid(1),), (Vid(3),), (), ()]
    joiner, follower = r.vehicles[3], r.vehicles[2]
    assert joiner.role == "Follower" and joiner.automaton == "FollowerHA"
    assert joiner.leader == Vid(1)
    assert follower.leader == Vid(3)
    assert follower.mode == "Follow" and joiner.mode == "Follow"
    assert r.vehicles[1].role == "Leader"


def test_the_leader_drives_once_per_period(road) -> None:
    r = road({1: ("Leader", None)}, choice={})
    r.run(5)
    assert [o.commands for o in r.outputs[1]] == [(("drive", ()),)] * 5


def test_two_joiners_three_followers_each_joins_its_own_follower(road) -> None:
    roles = {1: ("Leader", None), 2: ("Follower", 1), 3: ("Follower", 1), 4: ("Follower", 1),
             5: ("Joiner", None), 6: ("Joiner", None)}
    r = road(roles, choice={5: 2, 6: 4})
    r.run(60)
    v = r.vehicles
    assert v[5].role == "Follower" and v[6].role == "Follower"
    assert v[5].leader == Vid(1) and v[6].leader == Vid(1)
    assert v[2].leader == Vid(5) and v[4].leader == Vid(6)
    assert v[3].leader == Vid(1)                 # asked by both, chosen by neither
    for a in (2, 3, 4, 5, 6):
        assert v[a].mode == "Follow", (a, v[a].mode)
    # each joiner told every follower its answer, True only to its own
    flags = [(src, dst, vals) for k, src, dst, vals in r.messages()
             if k == "send" and src in (5, 6) and vals in ((True,), (False,))]
    assert sorted(flags) == sorted([(5, 2, (True,)), (5, 3, (False,)), (5, 4, (False,)),
                                    (6, 2, (False,)), (6, 3, (False,)), (6, 4, (True,))])
