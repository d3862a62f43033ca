"""A whole join of the paper's platoon protocol over the in-memory transport."""

from __future__ import annotations

import pytest

from picc.runtime import Vid
from picc.runtime.values import Chan

from .join import Scenario
from .lowered import lowered_platoon
from .tables import platoon

# every test runs on the hand-lowered tables and on picc.lower's output
PROGRAMS = pytest.mark.parametrize("program", [platoon, lowered_platoon],
                                   ids=["hand", "lowered"])


def one_join(program=platoon, **kw) -> Scenario:
    s = Scenario(program(), [(1, "Leader", None), (2, "Follower", 1),
                                        (3, "Joiner", None)], {3: 2}, **kw)
    s.run(40)
    return s


X, Y = Chan(3, 1), Chan(2, 1)      # the joiner's broadcast name, the follower's private one

# (kind, from, to, chan, values, state, line) of each message of one join, in order
JOIN = [
    ("bcast", 3, None, None, (X,), "Joiner.2", 34),             # broadcast of x
    ("send", 2, 3, X, (Y,), "Cooperate.3", 21),                 # y on x
    ("send", 2, 3, Y, (Vid(2),), "Ident.1", 20),                # id on y
    ("send", 3, 2, Y, (True,), "Ans", 31),                    # flag
    ("send", 2, 3, Y, (Vid(1),), "Send_Ldr.1", 18),             # leader
    ("send", 3, 2, Y, (Vid(3),), "Wait.1", 28),                 # new leader
    ("send", 2, 3, Y, (), "Align.2", 16),                       # space made
    ("send", 3, 2, Y, (), "Merge.2", 27),                       # merge done
]


def _rows(s: Scenario):
    return [(e.kind, e.vehicle, e.peer, e.chan, e.values, e.state, e.line) for e in s.messages()]


@PROGRAMS
def test_one_join_exact_message_sequence(program):
    s = one_join(program)
    assert _rows(s) == JOIN
    # every offer was taken, by the right vehicle, in the same order
    recvs = [(e.kind, e.vehicle, e.peer, e.chan, e.values) for e in s.events("recv", "brecv")
             if e.peer != e.vehicle]
    assert recvs == [("brecv", 2, 3, None, (X,))] + [
        ("recv", to, frm, chan, vals) for _, frm, to, chan, vals, _, _ in JOIN[1:]]
    assert [type(m).__name__ for _, m in s.net.log].count("Taken") == 7


@PROGRAMS
def test_one_join_ends_with_the_joiner_as_follower(program):
    s = one_join(program)
    f, j = s.by_addr[2], s.by_addr[3]
    assert j.role == "Follower" and j.automaton == "FollowerHA" and j.mode == "Follow"
    assert f.leader == Vid(3) and j.leader == Vid(1)
    assert f.leader_vars["L"] == Vid(3) and j.leader_vars["L"] == Vid(1)
    assert f.mode == "Follow"
    assert s.outputs[-1][3].commands == (("keep_dist", ()),)
    assert s.outputs[-1][3].longitudinal.target == Vid(1)
    assert s.outputs[-1][2].longitudinal.target == Vid(3)
    modes_j = [c.to_mode for row in s.outputs for c in row[3].transitions]
    modes_f = [c.to_mode for row in s.outputs for c in row[2].transitions]
    assert modes_j == ["InitiateJoin", "WaitForSpace", "Merge", "Follow"]
    assert modes_f == ["MakeSpace", "MergeStart", "Follow"]
    assert [e.name for e in s.events("role")] == ["Follower"]
    assert f.stats.dropped_signals == 0 and j.stats.dropped_signals == 0


@PROGRAMS
def test_join_waits_for_the_automaton_guards(program):
    """Without the low level reaching the gap, the join stops at alignment."""
    s = Scenario(program(), [(1, "Leader", None), (2, "Follower", 1), (3, "Joiner", None)],
                 {3: 2})
    s.cue = lambda: None           # the car never reaches the gap
    s.run(40)
    assert len(s.messages()) == 5  # up to "leader": the joiner's new-leader waits for align_done
    assert s.by_addr[3].mode == "InitiateJoin" and s.by_addr[3].role == "Joiner"


@PROGRAMS
def test_two_joiners_three_followers_both_complete(program):
    s = Scenario(program(), [(1, "Leader", None), (2, "Follower", 1), (3, "Follower", 2),
                             (4, "Follower", 3), (5, "Joiner", None), (6, "Joiner", None)],
                 {5: 3, 6: 4})
    s.run(60)
    v = s.by_addr
    assert v[5].role == "Follower" and v[6].role == "Follower"
    assert (v[3].leader, v[5].leader) == (Vid(5), Vid(2))
    assert (v[4].leader, v[6].leader) == (Vid(6), Vid(3))
    assert v[2].leader == Vid(1)
    flags = [(e.vehicle, e.values) for e in s.messages() if e.state == "Ans"]
    assert sorted(flags) == [(5, (False,)), (5, (False,)), (5, (True,)),
                             (6, (False,)), (6, (False,)), (6, (True,))]
    assert all(x.mode == "Follow" for x in s.vehicles[1:])
    # each joiner's merge-done went to its chosen follower only
    done = [(e.vehicle, e.peer) for e in s.messages() if e.state == "Merge.2"]
    assert sorted(done) == [(5, 3), (6, 4)]


@PROGRAMS
def test_runs_are_deterministic(program):
    def trace():
        s = Scenario(program(), [(1, "Leader", None), (2, "Follower", 1), (3, "Follower", 2),
                                 (4, "Joiner", None), (5, "Joiner", None)], {4: 2, 5: 3})
        s.run(50)
        return ([str(e) for e in s.events()], [repr(m) for _, m in s.net.log],
                [v.stats.as_dict() for v in s.vehicles])
    assert trace() == trace()


@pytest.mark.parametrize("trace", [True, False])
def test_join_without_trace_reaches_the_same_end(trace):
    s = one_join(trace=trace)
    assert s.by_addr[3].role == "Follower" and s.by_addr[2].leader == Vid(3)
    assert [repr(m) for _, m in s.net.log] == [repr(m) for _, m in one_join().net.log]


@PROGRAMS
def test_every_event_points_at_a_state_of_its_behavior_and_its_spec_line(program):
    prog = program()
    s = one_join(program)
    kinds = set()
    for e in s.events():
        kinds.add(e.kind)
        names = {st.name: st.line for st in prog.behaviors[e.behavior].states}
        assert names.get(e.state) == e.line, e
    assert kinds == {"send", "recv", "bcast", "brecv", "command", "query", "service", "answer",
                     "sig_out", "sig_in", "role", "fresh"}
    f = s.by_addr[2].stats
    assert (f.offers, f.receives, f.broadcasts_received, f.signals_out, f.signals_in) == \
        (4, 3, 1, 2, 1)
