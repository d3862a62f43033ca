"""Signals between behavior and automaton, transitions, roles."""

from __future__ import annotations

from picc.runtime import LawCall, MemoryTransport, StaticObservations, Vehicle, Vid
from picc.runtime.ir import (
    AutomatonTable,
    Call,
    Command,
    End,
    LawRef,
    ModeTable,
    ParamInfo,
    Query,
    Replicate,
    SigIn,
    SigOut,
    TransitionTable,
)

from .asm import NEXT, Asm
from .util import one_mode, program

OBS = StaticObservations(default=0.0)


def tr(signal, target, *, guard=None, resets=(), emits=(), become=False, priority=0, line=1):
    return TransitionTable(line, signal, guard, "", tuple(resets), tuple(emits), target, become,
                           priority)


def vehicle(prog, role, addr=1, **kw):
    return Vehicle(prog, addr, role, MemoryTransport().endpoint(addr), **kw)


def _go_done() -> Asm:
    a = Asm("B")          # 'go . done . 'fin
    a.define("B", [], [], 1)
    a.op(SigOut("go", NEXT), 1)
    a.op(SigIn("done", NEXT), 2)
    a.op(Command("fin", (), NEXT), 3)
    a.op(End(), 3)
    return a


def test_signals_both_ways_output_seen_next_period():
    aut = one_mode("H", "A", [tr("go", "B", emits=("done",))], modes={"B": []})
    v = vehicle(program(_go_done(), automata=[aut], roles={"B": "H"}), "B")
    out = v.step(0.1, OBS)
    assert out.signals_to_automaton == ("go",)
    assert out.signals_from_automaton == ("done",)
    assert out.mode == "B" and out.commands == ()          # the behavior has not seen it yet
    assert [(c.from_mode, c.to_mode, c.signal, c.reason) for c in out.transitions] == \
        [("A", "B", "go", "transition")]
    assert v.latched == {"done": 1}
    out = v.step(0.2, OBS)
    assert out.commands == (("fin", ()),) and v.latched == {}
    assert [e.kind for e in out.events] == ["sig_in", "command"]


def test_emitted_signal_stays_latched_until_a_thread_takes_it():
    # the guard fires at once; the behavior only reaches 'done' three periods later
    a = Asm("B")
    a.define("W2", [], [], 4)
    a.op(Call(("B", "W3"), ()), 4)
    a.define("W3", [], [], 5)
    a.op(SigIn("done", NEXT), 5)
    a.op(Command("fin", (), NEXT), 5)
    a.op(End(), 5)
    a.define("B", [], [], 1)
    a.op(Call(("B", "W2"), ()), 1)
    aut = one_mode("H", "A", [tr(None, "B", emits=("done",))], modes={"B": []})
    v = vehicle(program(a, automata=[aut], roles={"B": "H"}), "B")
    cmds = [v.step(k * 0.1, OBS).commands for k in range(1, 5)]
    assert cmds == [(), (), (("fin", ()),), ()]


def test_at_most_one_transition_per_period_and_priority_order():
    # A -> B by guard (priority 1), A -> C by guard (priority 0): C wins; B -> D at once, next period
    always = lambda o, p, lv: True
    aut = one_mode("H", "A", [tr(None, "B", guard=always, priority=1),
                              tr(None, "C", guard=always, priority=0)],
                   modes={"B": [], "C": [tr(None, "D", guard=always)], "D": []})
    a = Asm("B")
    a.define("B", [], [], 1)
    a.op(End(), 1)
    v = vehicle(program(a, automata=[aut], roles={"B": "H"}), "B")
    assert [v.step(k * 0.1, OBS).mode for k in range(1, 4)] == ["C", "D", "D"]
    assert v.stats.transitions == 2


def test_equal_priority_keeps_table_order_and_guards_read_observations():
    def far(o, p, lv):
        return o.observe("dist_x", lv["L"]) > p["d"]
    aut = one_mode("H", "A", [tr(None, "Far", guard=far), tr(None, "Other")],
                   modes={"Far": [], "Other": []}, variables=("L",),
                   initial_resets=(("L", "ldr"),),
                   params={"d": ParamInfo(5.0, "m")})
    a = Asm("B")
    a.define("B", [], [], 1)
    a.op(End(), 1)
    prog = program(a, automata=[aut], roles={"B": "H"})
    near = StaticObservations({("dist_x", Vid(2)): 3.0})
    assert vehicle(prog, "B", leader=Vid(2)).step(0.1, near).mode == "Other"
    assert vehicle(prog, "B", leader=Vid(2), params={"d": 1.0}).step(0.1, near).mode == "Far"


def test_dropped_and_ignored_signals_are_counted():
    a = Asm("B")          # 'stray . 'go . B
    a.define("B", [], [], 1)
    a.op(SigOut("stray", NEXT), 1)
    a.op(SigOut("go", NEXT), 1)
    a.op(Call(("B", "B"), ()), 1)
    never = lambda o, p, lv: False
    aut = one_mode("H", "A", [tr("go", "B", guard=never)], modes={"B": []})
    v = vehicle(program(a, automata=[aut], roles={"B": "H"}), "B")
    for k in range(1, 4):
        assert v.step(k * 0.1, OBS).mode == "A"
    assert v.stats.dropped_signals == 3 and v.stats.ignored_signals == 3
    assert v.stats.transitions == 0


def test_resets_in_order_evaluated_on_the_values_before():
    # L' := L, L := ldr  (the Follower's align_start): L' gets the old L
    a = Asm("B")          # get_id(i) . 'set_ldr<i> . 'go
    a.define("B", [], ["i"], 1)
    a.op(Query("get_id", (a.v("i"),), NEXT), 1)
    a.op(Command("set_ldr", (a.v("i"),), NEXT), 1)
    a.op(SigOut("go", NEXT), 1)
    a.op(End(), 1)
    aut = AutomatonTable(
        "H", {}, ("L", "M", "L'"), "A", (("L", "ldr"),),
        {"A": ModeTable("A", 1, LawRef("f_x", ("L",)), LawRef("g_y", ()), (
            tr("go", "B", resets=(("L'", "L"), ("L", "ldr"), ("M", "L"))),)),
         "B": ModeTable("B", 2, LawRef("f_x", ("L",)), LawRef("f_y", ("L'",)), ())},
        ("go",), ())
    v = vehicle(program(a, automata=[aut], roles={"B": "H"}), "B", addr=4, leader=Vid(1))
    assert v.leader_vars == {"L": Vid(1), "M": None, "L'": None}
    out = v.step(0.1, OBS)
    assert v.leader_vars == {"L": Vid(4), "M": Vid(1), "L'": Vid(1)}
    assert out.longitudinal == LawCall("f_x", Vid(4), (Vid(4),))
    assert out.lateral == LawCall("f_y", Vid(1), (Vid(1),))


def _roles() -> tuple[Asm, Asm]:
    a = Asm("J")          # J = 'x . F     (x, a command)
    a.define("J", [], [], 1)
    a.op(Command("x", (), NEXT), 1)
    a.op(Call(("F", "F"), ()), 1)
    f = Asm("F")          # F = 'f . F
    f.define("F", [], [], 2)
    f.op(Command("f", (), NEXT), 2)
    f.op(Call(("F", "F"), ()), 2)
    return a, f


def test_role_change_switches_automaton_carrying_leader_variables():
    a, f = _roles()
    ja = one_mode("JA", "D", variables=("L", "K"), initial_resets=(("L", "ldr"), ("K", "ldr")))
    fa = AutomatonTable("FA", {}, ("L", "Q"), "Follow", (("Q", "ldr"),),
                        {"Follow": ModeTable("Follow", 1, LawRef("f_x", ("L",)),
                                             LawRef("g_y", ()), ())}, (), ())
    prog = program(a, f, automata=[ja, fa], roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(7))
    out = v.step(0.1, OBS)
    assert (out.role, out.automaton, out.mode) == ("F", "FA", "Follow")
    assert v.leader_vars == {"L": Vid(7), "Q": Vid(7)}
    assert [(c.from_automaton, c.to_automaton, c.reason) for c in out.transitions] == \
        [("JA", "FA", "role")]
    assert [e.kind for e in out.events] == ["command", "role"]
    assert out.events[1].name == "F"
    assert v.step(0.2, OBS).commands == (("f", ()),)
    assert v.stats.role_changes == 1


def test_become_then_role_change_keeps_the_automaton():
    a, f = _roles()
    # JA becomes FA on its first period; the behavior changes role in the same period
    always = lambda o, p, lv: True
    ja = one_mode("JA", "D", [tr(None, "FA", guard=always, become=True, emits=("m",))],
                  variables=("L",), initial_resets=(("L", "ldr"),))
    fa = AutomatonTable("FA", {}, ("L", "L'"), "Follow", (("L'", "ldr"),),
                        {"Follow": ModeTable("Follow", 1, LawRef("f_x", ("L",)),
                                             LawRef("g_y", ()), ()),
                         "Other": ModeTable("Other", 1, LawRef("f_x", ("L",)),
                                            LawRef("g_y", ()), ())}, (), ())
    prog = program(a, f, automata=[ja, fa], roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(3))
    out = v.step(0.1, OBS)
    # the role change ran first (in the behavior step): JA -> FA by role; no become left
    assert [c.reason for c in out.transitions] == ["role"]
    assert (v.role, v.automaton) == ("F", "FA")
    # now the other order: become first, role change a period later
    a2 = Asm("J")
    a2.define("J", [], [], 1)
    a2.op(Call(("J", "J2"), ()), 1)
    a2.define("J2", [], [], 1)
    a2.op(Call(("F", "F"), ()), 1)
    prog = program(a2, f, automata=[ja, fa], roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(3))
    out = v.step(0.1, OBS)
    assert [(c.from_automaton, c.to_automaton, c.to_mode, c.reason) for c in out.transitions] \
        == [("JA", "FA", "Follow", "become")]
    assert out.signals_from_automaton == ("m",)
    assert v.leader_vars == {"L": Vid(3), "L'": Vid(3)} and v.role == "J"
    out = v.step(0.2, OBS)
    assert v.role == "F" and out.transitions == ()      # already bound automaton: nothing changes
    assert v.stats.role_changes == 1


def _signal_then_role() -> Asm:
    a = Asm("J")          # J = 'lead . F
    a.define("J", [], [], 1)
    a.op(SigOut("lead", NEXT), 1)
    a.op(Call(("F", "F"), ()), 1)
    return a


def _follow_sends(sig: str | None) -> Asm:
    f = Asm("F")          # F = ['sig .] 'f . F2, F2 = 'f . F2
    f.define("F", [], [], 2)
    if sig is not None:
        f.op(SigOut(sig, NEXT), 2)
    f.op(Command("f", (), NEXT), 2)
    f.op(Call(("F", "F2"), ()), 2)
    f.define("F2", [], [], 3)
    f.op(Command("f", (), NEXT), 3)
    f.op(Call(("F", "F2"), ()), 3)
    return f


def _fa(follow=(), **modes) -> AutomatonTable:
    return one_mode("FA", "Follow", follow, variables=("L",), initial_resets=(("L", "ldr"),),
                    modes=modes)


def test_signals_sent_before_a_role_change_are_the_old_automatons():
    # 'lead . Follower: the old role's automaton takes lead (its become), as
    # the verifier's interleaving semantics has it; nothing is dropped
    ja = one_mode("JA", "D", [tr("lead", "FA", become=True, emits=("m",))],
                  variables=("L",), initial_resets=(("L", "ldr"),))
    prog = program(_signal_then_role(), _follow_sends(None), automata=[ja, _fa()],
                   roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(5))
    out = v.step(0.1, OBS)
    assert [(c.from_automaton, c.to_automaton, c.reason) for c in out.transitions] == \
        [("JA", "FA", "become")]
    assert (out.role, out.automaton, out.mode) == ("F", "FA", "Follow")
    assert out.signals_to_automaton == ("lead",) and out.signals_from_automaton == ("m",)
    assert v.stats.dropped_signals == 0
    # a signal the old automaton has no transition for is dropped by it (and
    # counted), not handed to the new role's automaton
    ja2 = one_mode("JA", "D", [], variables=("L",), initial_resets=(("L", "ldr"),))
    fa2 = _fa([tr("lead", "Led")], Led=())
    prog = program(_signal_then_role(), _follow_sends(None), automata=[ja2, fa2],
                   roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(5))
    out = v.step(0.1, OBS)
    assert (out.automaton, out.mode) == ("FA", "Follow")
    assert [c.reason for c in out.transitions] == ["role"]
    assert v.stats.dropped_signals == 1


def test_signals_sent_after_a_role_change_are_the_new_automatons():
    # 'lead . F with F = 'ready . ...: lead goes to JA (its transition) before
    # the role changes; ready, sent once F runs (the next period: the call
    # yields), to FA
    ja = one_mode("JA", "D", [tr("lead", "D2")], variables=("L",),
                  initial_resets=(("L", "ldr"),), modes={"D2": ()})
    fa = _fa([tr("ready", "Ready")], Ready=())
    prog = program(_signal_then_role(), _follow_sends("ready"), automata=[ja, fa],
                   roles={"J": "JA", "F": "FA"})
    v = vehicle(prog, "J", leader=Vid(5))
    out = v.step(0.1, OBS)
    assert [(c.from_automaton, c.from_mode, c.to_automaton, c.to_mode, c.reason)
            for c in out.transitions] == [("JA", "D", "JA", "D2", "transition"),
                                          ("JA", "D2", "FA", "Follow", "role")]
    assert out.signals_to_automaton == ("lead",)
    out = v.step(0.2, OBS)
    assert out.signals_to_automaton == ("ready",)
    assert [(c.from_mode, c.to_mode) for c in out.transitions] == [("Follow", "Ready")]
    assert v.stats.dropped_signals == 0


def test_a_role_without_automaton_has_no_laws():
    a, f = _roles()
    v = vehicle(program(a, f), "J")
    out = v.step(0.1, OBS)
    assert (out.automaton, out.mode, out.longitudinal.law) == ("", "", "")


def test_replication_guarded_by_an_automaton_signal():
    """!tick . 'fin with an automaton that emits tick every period."""
    a = Asm("B")
    a.define("B", [], [], 1)
    a.op(Replicate(NEXT), 1)
    a.op(SigIn("tick", NEXT), 1)
    a.op(Command("fin", (), NEXT), 1)
    a.op(End(), 1)
    always = lambda o, p, lv: True
    aut = one_mode("H", "A", [tr(None, "A", guard=always, emits=("tick",))])
    v = vehicle(program(a, automata=[aut], roles={"B": "H"}), "B")
    cmds = [v.step(k * 0.1, OBS).commands for k in range(1, 5)]
    assert cmds == [(), (("fin", ()),), (("fin", ()),), (("fin", ()),)]
    assert len(v.threads) == 1 and v.stats.signals_in == 3
