"""The per-period scheduling rules of docs/semantics.md, one test per rule."""

from __future__ import annotations

import pytest

from picc.runtime import Broadcast, LawCall, MemoryTransport, StaticObservations, Vehicle, Vid
from picc.runtime.ir import (
    Bcast,
    BRecv,
    Call,
    Command,
    End,
    Fork,
    Fresh,
    Lit,
    Match,
    Query,
    Recv,
    Replicate,
    Select,
    Send,
    Service,
    Tau,
)
from picc.runtime.values import Chan

from .asm import NEXT, Asm
from .tables import platoon
from .util import events, program, run

OBS = StaticObservations(default=0.0)


def vehicle(prog, role, addr=1, net=None, **kw):
    net = net or MemoryTransport()
    return Vehicle(prog, addr, role, net.endpoint(addr), **kw)


def test_leader_drives_exactly_once_per_period():
    v = vehicle(platoon(), "Leader")
    for k in range(1, 6):
        out = v.step(k * 0.1, OBS)
        assert out.commands == (("drive", ()),)
        assert [e.kind for e in out.events] == ["command"]
        assert out.events[0].state == "Leader" and out.events[0].line == 11
    assert v.stats.periods == 5 and v.stats.commands == 5


def test_follower_idle_keeps_distance_once_per_period():
    v = vehicle(platoon(), "Follower", leader=Vid(9))
    first = v.step(0.1, OBS)
    assert first.commands == ()           # the fork and the calls take the first period
    for k in range(2, 6):
        assert v.step(k * 0.1, OBS).commands == (("keep_dist", ()),)
    assert [t.state.name for t in v.threads] == ["Follow", "Cooperate"]
    out = v.step(0.6, OBS)
    assert (out.automaton, out.mode) == ("FollowerHA", "Follow")
    assert out.longitudinal == LawCall("f_x", Vid(9), (Vid(9),))
    assert out.lateral == LawCall("f_y", Vid(9), (Vid(9),))


def _pair(recv_first: bool) -> Asm:
    """P = (new c)('c<True> . 'sent || c(v) . 'got<v>), branches in either order."""
    a = Asm("P")
    a.define("P", [], ["c", "v"], 1)
    a.op(Fresh((a.v("c"),), NEXT), 1)
    order = (a.label("r"), a.label("s")) if recv_first else (a.label("s"), a.label("r"))
    a.op(Fork(order), 1)
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 2, label="s")
    a.op(Command("sent", (), NEXT), 2)
    a.op(End(), 2)
    a.op(Recv(a.v("c"), (a.v("v"),), NEXT), 3, label="r")
    a.op(Command("got", (a.v("v"),), NEXT), 3)
    a.op(End(), 3)
    return a


@pytest.mark.parametrize("recv_first", [True, False])
def test_local_synchronisation_within_one_period(recv_first):
    v = vehicle(program(_pair(recv_first)), "P", addr=4)
    out = v.step(0.1, OBS)
    assert sorted(out.commands) == [("got", (True,)), ("sent", ())]
    comm = [(e.kind, e.chan, e.peer, e.values) for e in out.events if e.kind in ("send", "recv")]
    assert sorted(comm) == [("recv", Chan(4, 1), 4, (True,)), ("send", Chan(4, 1), 4, (True,))]
    assert v.stats.local_syncs == 1 and v.stats.offers == 0
    assert v.threads == ()
    assert v.endpoint.transport.log == []       # nothing went on the bus


def _remote() -> tuple[Asm, Asm]:
    a = Asm("A")          # (new x)('b<x> || x(v) . 'got<v>)
    a.define("A", [], ["x", "v"], 1)
    a.op(Fresh((a.v("x"),), NEXT), 1)
    a.op(Fork((a.label("b"), a.label("r"))), 1)
    a.op(Bcast((a.v("x"),), NEXT), 1, label="b")
    a.op(End(), 1)
    a.op(Recv(a.v("x"), (a.v("v"),), NEXT), 1, label="r")
    a.op(Command("got", (a.v("v"),), NEXT), 1)
    a.op(End(), 1)
    b = Asm("B")          # r(x) . 'x<True> . 'sent
    b.define("B", [], ["x"], 2)
    b.op(BRecv((b.v("x"),), NEXT), 2)
    b.op(Send(b.v("x"), (Lit(True),), NEXT), 2)
    b.op(Command("sent", (), NEXT), 2)
    b.op(End(), 2)
    return a, b


def test_remote_offer_and_taken():
    a, b = _remote()
    prog = program(a, b)
    net = MemoryTransport()
    va, vb = vehicle(prog, "A", 1, net), vehicle(prog, "B", 2, net)
    outs = run([va, vb], 5)
    cmds = [[o.commands for o in row] for row in outs]
    # period 2: B takes the broadcast and offers; 3: A takes the offer; 4: B sees Taken
    assert cmds[2][0] == (("got", (True,)),)
    assert cmds[3][1] == (("sent", ()),)
    assert all(c == () for k, row in enumerate(cmds) for i, c in enumerate(row)
               if (k, i) not in ((2, 0), (3, 1)))
    kinds = [type(m).__name__ for _, m in net.log]
    assert kinds == ["Broadcast", "Offer", "Taken"]
    offer = net.log[1][1]
    assert (offer.src, offer.dst, offer.seq, offer.chan, offer.values) == (2, 1, 1, Chan(1, 1), (True,))
    assert vb.peers == {Chan(1, 1): 1} and va.peers == {Chan(1, 1): 2}
    recv = [e for e in events(outs, ("recv",))]
    assert len(recv) == 1 and recv[0].vehicle == 1 and recv[0].peer == 2


def test_broadcast_reaches_ready_receivers_only_never_self():
    a = Asm("A")          # 'b<True> || r(x) . 'self_got   -- a vehicle never hears itself
    a.define("A", [], ["x"], 1)
    a.op(Fork((a.label("r"), a.label("b"))), 1)
    a.op(BRecv((a.v("x"),), NEXT), 1, label="r")
    a.op(Command("self_got", (), NEXT), 1)
    a.op(End(), 1)
    a.op(Bcast((Lit(True),), NEXT), 1, label="b")
    a.op(End(), 1)
    b = Asm("B")          # r(x) . 'got<x>
    b.define("B", [], ["x"], 2)
    b.op(BRecv((b.v("x"),), NEXT), 2)
    b.op(Command("got", (b.v("x"),), NEXT), 2)
    b.op(End(), 2)
    c = Asm("C")          # nobody ready: waits on a private channel forever
    c.define("C", [], ["z"], 3)
    c.op(Fresh((c.v("z"),), NEXT), 3)
    c.op(Recv(c.v("z"), (), NEXT), 3)
    c.op(End(), 3)
    prog = program(a, b, c)
    net = MemoryTransport()
    vs = [vehicle(prog, "A", 1, net), vehicle(prog, "B", 2, net), vehicle(prog, "C", 3, net)]
    outs = run(vs, 3)
    assert outs[1][1].commands == (("got", (True,)),)
    assert all(o.commands == () for row in outs for o in row[::2])
    assert vs[0].stats.broadcasts == 1 and vs[0].stats.broadcasts_received == 0
    assert vs[1].stats.broadcasts_received == 1
    assert vs[2].stats.broadcasts_lost == 1
    assert [e.kind for e in outs[1][1].events] == ["brecv", "command"]


def test_radio_range_limits_broadcasts():
    a, b = _remote()
    prog = program(a, b)
    pos = {1: 0.0, 2: 50.0, 3: 500.0}
    net = MemoryTransport(radio_range_m=100.0, position=pos.__getitem__)
    va, near, far = (vehicle(prog, "A", 1, net), vehicle(prog, "B", 2, net),
                     vehicle(prog, "B", 3, net))
    run([va, near, far], 2)
    assert near.stats.broadcasts_received == 1
    assert far.stats.broadcasts_received == 0 and far.stats.broadcasts_lost == 0


def _replicated_ticker() -> Asm:
    a = Asm("R")          # !r(x) . 'got<x>
    a.define("R", [], ["x"], 1)
    a.op(Replicate(NEXT), 1)
    a.op(BRecv((a.v("x"),), NEXT), 1)
    a.op(Command("got", (a.v("x"),), NEXT), 1)
    a.op(End(), 1)
    s = Asm("S")          # 'b<id> via get_id
    s.define("S", [], ["id"], 2)
    s.op(Query("get_id", (s.v("id"),), NEXT), 2)
    s.op(Bcast((s.v("id"),), NEXT), 2)
    s.op(End(), 2)
    return program(a, s)


def test_replication_spawns_a_copy_per_broadcast():
    prog = _replicated_ticker()
    net = MemoryTransport()
    vs = [vehicle(prog, "R", 1, net)] + [vehicle(prog, "S", k, net) for k in (2, 3, 4)]
    outs = run(vs, 3)
    assert outs[1][0].commands == (("got", (Vid(2),)), ("got", (Vid(3),)), ("got", (Vid(4),)))
    assert vs[0].stats.threads_spawned == 4 and len(vs[0].threads) == 1
    assert [e.peer for e in outs[1][0].events if e.kind == "brecv"] == [2, 3, 4]
    # still ready afterwards: one more broadcast, one more copy
    later = vehicle(prog, "S", 5, net)
    outs = run(vs + [later], 2, start=4)
    assert outs[1][0].commands == (("got", (Vid(5),)),)


def test_replicated_call_gets_a_fresh_frame_per_copy():
    """(new c)(!L(c) || 'c<True> || 'c<False>) with L(c) = c(v) . 'got<v>."""
    a = Asm("P")
    a.define("L", ["c"], ["v"], 1)
    a.op(Recv(a.v("c"), (a.v("v"),), NEXT), 1)
    a.op(Command("got", (a.v("v"),), NEXT), 1)
    a.op(End(), 1)
    entry = a.defs["L"].entry
    a.define("P", [], ["c"], 2)
    a.op(Fresh((a.v("c"),), NEXT), 2)
    a.op(Fork((a.label("rep"), a.label("t"), a.label("f"))), 2)
    a.op(Replicate(entry, ("P", "L"), (a.v("c"),)), 2, label="rep")
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 2, label="t")
    a.op(End(), 2)
    a.op(Send(a.v("c"), (Lit(False),), NEXT), 2, label="f")
    a.op(End(), 2)
    v = vehicle(program(a), "P")
    out = v.step(0.1, OBS)
    assert out.commands == (("got", (True,)), ("got", (False,)))
    assert [t.state.name for t in v.threads] == ["P.2"]
    assert v.stats.local_syncs == 2


def _match(default: bool) -> Asm:
    a = Asm("M")          # get_id(i) . i:[True => 'yes, _ => 'other]
    a.define("M", [], ["i"], 1)
    a.op(Query("get_id", (a.v("i"),), NEXT), 1)
    a.op(Match(a.v("i"), ((Lit(True), a.label("y")),), a.label("d") if default else None), 1)
    a.op(Command("yes", (), NEXT), 1, label="y")
    a.op(End(), 1)
    a.op(Command("other", (), NEXT), 1, label="d")
    a.op(End(), 1)
    return a


def test_match_with_and_without_default():
    assert vehicle(program(_match(True)), "M").step(0.1, OBS).commands == (("other", ()),)
    v = vehicle(program(_match(False)), "M")
    assert v.step(0.1, OBS).commands == ()
    assert v.threads == ()


def test_match_compares_values_not_truthiness():
    a = Asm("M")          # (new c) c:[True => 'wrong, c => 'same]
    a.define("M", [], ["c", "d"], 1)
    a.op(Fresh((a.v("c"), a.v("d")), NEXT), 1)
    a.op(Match(a.v("c"), ((Lit(True), a.label("w")), (a.v("d"), a.label("w")),
                          (a.v("c"), a.label("s"))), None), 1)
    a.op(Command("wrong", (), NEXT), 1, label="w")
    a.op(End(), 1)
    a.op(Command("same", (), NEXT), 1, label="s")
    a.op(End(), 1)
    assert vehicle(program(a), "M").step(0.1, OBS).commands == (("same", ()),)


def _select(first_sender: bool, second_sender: bool, tau: bool = False) -> Asm:
    """(new c, d)( c(v).'a + d(v).'b [+ tau.'t] || ['c<True>] || ['d<False>] )"""
    a = Asm("S")
    a.define("S", [], ["c", "d", "v"], 1)
    a.op(Fresh((a.v("c"), a.v("d")), NEXT), 1)
    branches = [a.label("sel")]
    if first_sender:
        branches.append(a.label("sc"))
    if second_sender:
        branches.append(a.label("sd"))
    # senders first so they are blocked when the choice runs
    a.op(Fork(tuple(branches[1:] + branches[:1])), 1)
    sel = [a.label("bc"), a.label("bd")] + ([a.label("bt")] if tau else [])
    a.op(Select(tuple(sel)), 2, label="sel")
    a.op(Recv(a.v("c"), (a.v("v"),), NEXT), 2, label="bc")
    a.op(Command("a", (a.v("v"),), NEXT), 2)
    a.op(End(), 2)
    a.op(Recv(a.v("d"), (a.v("v"),), NEXT), 2, label="bd")
    a.op(Command("b", (a.v("v"),), NEXT), 2)
    a.op(End(), 2)
    if tau:
        a.op(Tau(NEXT), 2, label="bt")
        a.op(Command("t", (), NEXT), 2)
        a.op(End(), 2)
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 3, label="sc")
    a.op(End(), 3)
    a.op(Send(a.v("d"), (Lit(False),), NEXT), 3, label="sd")
    a.op(End(), 3)
    return a


def test_select_commits_to_the_first_ready_branch():
    v = vehicle(program(_select(True, True)), "S")
    out = v.step(0.1, OBS)
    assert out.commands == (("a", (True,)),)
    # the d-sender is left waiting: the other branch was dropped
    assert [t.state.name for t in v.threads] == ["S.11"]


def test_select_waits_then_commits_to_the_branch_that_receives():
    v = vehicle(program(_select(False, True)), "S")
    assert v.step(0.1, OBS).commands == (("b", (False,)),)
    assert v.threads == ()


def test_select_tau_branch_when_no_input_is_ready():
    v = vehicle(program(_select(False, False, tau=True)), "S")
    assert v.step(0.1, OBS).commands == (("t", ()),)


def test_blocked_select_takes_a_later_sender():
    """The choice blocks first; a sender arriving later in the period commits it."""
    a = Asm("S")
    a.define("S", [], ["c", "d", "v"], 1)
    a.op(Fresh((a.v("c"), a.v("d")), NEXT), 1)
    a.op(Fork((a.label("sel"), a.label("sd"))), 1)
    a.op(Select((a.label("bc"), a.label("bd"))), 2, label="sel")
    a.op(Recv(a.v("c"), (a.v("v"),), NEXT), 2, label="bc")
    a.op(Command("a", (), NEXT), 2)
    a.op(End(), 2)
    a.op(Recv(a.v("d"), (a.v("v"),), NEXT), 2, label="bd")
    a.op(Command("b", (a.v("v"),), NEXT), 2)
    a.op(End(), 2)
    a.op(Send(a.v("d"), (Lit(False),), NEXT), 3, label="sd")
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 3)
    a.op(End(), 3)
    v = vehicle(program(a), "S")
    out = v.step(0.1, OBS)
    assert out.commands == (("b", (False,)),)
    # the c-output finds no receiver: the c branch was dropped with the choice
    assert [t.state.name for t in v.threads] == ["S.10"]
    assert v.threads[0].status_name == "blocked"


def test_fresh_names_unique_across_copies_and_vehicles():
    a = Asm("R")          # !r(x) . (new y) 'got<y>
    a.define("R", [], ["x", "y"], 1)
    a.op(Replicate(NEXT), 1)
    a.op(BRecv((a.v("x"),), NEXT), 1)
    a.op(Fresh((a.v("y"),), NEXT), 1)
    a.op(Command("got", (a.v("y"),), NEXT), 1)
    a.op(End(), 1)
    s = Asm("S")          # (new u) 'b<u>
    s.define("S", [], ["u"], 2)
    s.op(Fresh((s.v("u"),), NEXT), 2)
    s.op(Bcast((s.v("u"),), NEXT), 2)
    s.op(End(), 2)
    prog = program(a, s)
    net = MemoryTransport()
    vs = [vehicle(prog, "R", 1, net), vehicle(prog, "R", 2, net),
          vehicle(prog, "S", 3, net), vehicle(prog, "S", 4, net)]
    outs = run(vs, 3)
    names = [e.values[0] for e in events(outs, ("fresh",))]
    assert len(names) == 6 and len(set(names)) == 6
    assert sorted(names) == [Chan(1, 1), Chan(1, 2), Chan(2, 1), Chan(2, 2), Chan(3, 1),
                             Chan(4, 1)]


def _service(wait_by_call: bool) -> Asm:
    """(new z)('svc<z, True> . z(ok) . 'res<ok>), the input now or after a call."""
    a = Asm("Q")
    a.define("W", ["z"], ["ok"], 2)
    a.op(Recv(a.v("z"), (a.v("ok"),), NEXT), 2)
    a.op(Command("res", (a.v("ok"),), NEXT), 2)
    a.op(End(), 2)
    a.define("Q", [], ["z", "ok"], 1)
    a.op(Fresh((a.v("z"),), NEXT), 1)
    a.op(Service("svc", a.v("z"), (Lit(True),), NEXT), 1)
    if wait_by_call:
        a.op(Call(("Q", "W"), (a.v("z"),)), 1)
    else:
        a.op(Recv(a.v("z"), (a.v("ok"),), NEXT), 1)
        a.op(Command("res", (a.v("ok"),), NEXT), 1)
        a.op(End(), 1)
    return a


@pytest.mark.parametrize("wait_by_call", [False, True])
def test_service_request_and_later_answer(wait_by_call):
    v = vehicle(program(_service(wait_by_call)), "Q", addr=7)
    out = v.step(0.1, OBS)
    assert [(r.token, r.name, r.args) for r in out.requests] == [(1, "svc", (True,))]
    assert v.pending_requests == (1,)
    v.answer(1, (False,))      # before the thread inputs on z (wait_by_call) or while it waits
    out = v.step(0.2, OBS)
    assert out.commands == (("res", (False,)),)
    ans = [e for e in out.events if e.kind == "answer"]
    assert len(ans) == 1 and ans[0].chan == Chan(7, 1) and ans[0].values == (False,)
    assert v.stats.answers == 1 and v.pending_requests == ()
    with pytest.raises(ValueError, match="no pending service request 1"):
        v.answer(1, (True,))


def test_answer_kept_until_someone_inputs():
    v = vehicle(program(_service(True)), "Q")
    v.step(0.1, OBS)
    v.answer(1, (True,))
    v.step(0.2, OBS)
    assert v.threads == ()
    assert v.stats.answers == 1


class _Low:
    def query(self, name, vehicle):
        return (Vid(vehicle.address + 100),)


def test_queries_builtin_and_lowlevel():
    a = Asm("Q")          # get_id(i) . get_ldr(l) . gps(g) . 'out<i, l, g>
    a.define("Q", [], ["i", "l", "g"], 1)
    a.op(Query("get_id", (a.v("i"),), NEXT), 1)
    a.op(Query("get_ldr", (a.v("l"),), NEXT), 1)
    a.op(Query("nearest", (a.v("g"),), NEXT), 1)
    a.op(Command("out", (a.v("i"), a.v("l"), a.v("g")), NEXT), 1)
    a.op(End(), 1)
    prog = program(a)
    v = vehicle(prog, "Q", addr=3, leader=Vid(1), lowlevel=_Low())
    assert v.step(0.1, OBS).commands == (("out", (Vid(3), Vid(1), Vid(103))),)
    with pytest.raises(RuntimeError, match="query nearest needs a low-level layer"):
        vehicle(prog, "Q").step(0.1, OBS)


def test_set_ldr_writes_the_register():
    a = Asm("S")          # get_id(i) . 'set_ldr<i> . get_ldr(l) . 'out<l>
    a.define("S", [], ["i", "l"], 1)
    a.op(Query("get_id", (a.v("i"),), NEXT), 1)
    a.op(Command("set_ldr", (a.v("i"),), NEXT), 1)
    a.op(Query("get_ldr", (a.v("l"),), NEXT), 1)
    a.op(Command("out", (a.v("l"),), NEXT), 1)
    a.op(End(), 1)
    v = vehicle(program(a), "S", addr=5, leader=Vid(1))
    assert v.step(0.1, OBS).commands == (("set_ldr", (Vid(5),)), ("out", (Vid(5),)))
    assert v.leader == Vid(5)


def test_blocked_local_sender_becomes_an_offer_when_the_name_gets_a_peer():
    """A = (new c, k)('c<True> . 'sent || 'b<c, k> || k(w)); B = r(x, k) . 'k<x> . x(v) . 'got<v>.

    A's output on c waits (no peer, no local receiver) until A takes B's message
    on k carrying c: c's peer is then B, and the waiting output becomes an offer."""
    a = Asm("A")
    a.define("A", [], ["c", "k", "w"], 1)
    a.op(Fresh((a.v("c"), a.v("k")), NEXT), 1)
    a.op(Fork((a.label("s"), a.label("b"), a.label("r"))), 1)
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 1, label="s")
    a.op(Command("sent", (), NEXT), 1)
    a.op(End(), 1)
    a.op(Bcast((a.v("c"), a.v("k")), NEXT), 1, label="b")
    a.op(End(), 1)
    a.op(Recv(a.v("k"), (a.v("w"),), NEXT), 1, label="r")
    a.op(End(), 1)
    b = Asm("B")
    b.define("B", [], ["x", "k", "v"], 2)
    b.op(BRecv((b.v("x"), b.v("k")), NEXT), 2)
    b.op(Send(b.v("k"), (b.v("x"),), NEXT), 2)
    b.op(Recv(b.v("x"), (b.v("v"),), NEXT), 2)
    b.op(Command("got", (b.v("v"),), NEXT), 2)
    b.op(End(), 2)
    net = MemoryTransport()
    prog = program(a, b)
    va, vb = vehicle(prog, "A", 1, net), vehicle(prog, "B", 2, net)
    outs = run([va, vb], 6)
    offers = [(k, m.src, m.chan) for k, m in net.log if type(m).__name__ == "Offer"]
    assert [(src, chan) for _, src, chan in offers] == [(2, Chan(1, 2)), (1, Chan(1, 1))]
    assert [(k, c) for k, row in enumerate(outs, 1) for c in row[1].commands] == [(4, ("got", (True,)))]
    assert [(k, c) for k, row in enumerate(outs, 1) for c in row[0].commands] == [(5, ("sent", ()))]
    assert va.threads == () and vb.threads == ()


def test_trace_off_gives_no_events_and_same_outputs():
    on, off = vehicle(platoon(), "Leader"), vehicle(platoon(), "Leader", trace=False)
    a, b = on.step(0.1, OBS), off.step(0.1, OBS)
    assert a.commands == b.commands and b.events == () and a.events


def test_unknown_role_and_parametric_entry_are_errors():
    with pytest.raises(ValueError, match="no behavior 'Nobody'"):
        vehicle(platoon(), "Nobody")


def test_offer_the_transport_gives_up_on_is_counted_and_the_sender_waits():
    b = Asm("B")          # r(x) . 'x<True> . 'sent
    b.define("B", [], ["x"], 2)
    b.op(BRecv((b.v("x"),), NEXT), 2)
    b.op(Send(b.v("x"), (Lit(True),), NEXT), 2)
    b.op(Command("sent", (), NEXT), 2)
    b.op(End(), 2)
    net = MemoryTransport()
    vb = vehicle(program(b), "B", 2, net)
    gone = net.endpoint(9)
    gone.send(Broadcast(9, (Chan(9, 1),)), 0.0)
    del net.endpoints[9]                  # the vehicle left: offers to it fail
    run([vb], 4)
    assert vb.stats.offers == 1 and vb.stats.undeliverable == 1
    assert [t.state.name for t in vb.threads] == ["B.1"]


def test_runaway_replication_is_stopped(monkeypatch):
    """(new c)(!c(x) . 'c<x> || 'c<True>) feeds itself within one period."""
    from picc.runtime import engine
    monkeypatch.setattr(engine, "MAX_THREADS", 500)
    a = Asm("P")
    a.define("P", [], ["c", "x"], 1)
    a.op(Fresh((a.v("c"),), NEXT), 1)
    a.op(Fork((a.label("rep"), a.label("s"))), 1)
    a.op(Replicate(a.label("g")), 1, label="rep")
    a.op(Recv(a.v("c"), (a.v("x"),), NEXT), 1, label="g")
    a.op(Send(a.v("c"), (a.v("x"),), NEXT), 1)
    a.op(End(), 1)
    a.op(Send(a.v("c"), (Lit(True),), NEXT), 1, label="s")
    a.op(End(), 1)
    v = vehicle(program(a), "P")
    with pytest.raises(RuntimeError, match="more than 500 threads"):
        v.step(0.1, OBS)


def test_service_answer_commits_a_waiting_choice():
    """(new z, d)('svc<z> . (z(ok) . 'got<ok> + d(v) . 'other))."""
    a = Asm("Q")
    a.define("Q", [], ["z", "d", "ok"], 1)
    a.op(Fresh((a.v("z"), a.v("d")), NEXT), 1)
    a.op(Service("svc", a.v("z"), (), NEXT), 1)
    a.op(Select((a.label("bz"), a.label("bd"))), 1)
    a.op(Recv(a.v("z"), (a.v("ok"),), NEXT), 1, label="bz")
    a.op(Command("got", (a.v("ok"),), NEXT), 1)
    a.op(End(), 1)
    a.op(Recv(a.v("d"), (a.v("ok"),), NEXT), 1, label="bd")
    a.op(Command("other", (), NEXT), 1)
    a.op(End(), 1)
    v = vehicle(program(a), "Q")
    out = v.step(0.1, OBS)
    assert out.commands == () and [t.status_name for t in v.threads] == ["blocked"]
    v.answer(out.requests[0].token, (True,))
    assert v.step(0.2, OBS).commands == (("got", (True,)),)
    assert v.threads == ()
