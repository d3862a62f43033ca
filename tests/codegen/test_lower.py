"""picc.lower on small specs: state naming, frame slots, each operator's
state, interface kinds, and the E04xx errors it reports itself."""

from __future__ import annotations

from pathlib import Path

import pytest

from picc.check.model import build_program
from picc.diagnostics import Diagnostics, SourceMap
from picc.driver import compile_file, prelude_spec
from picc.lower import PASSES, lower
from picc.runtime.ir import (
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
    SigIn,
    SigOut,
    Tau,
)
from picc.syntax.parser import parse


def lowered(tmp_path: Path, text: str):
    spec = tmp_path / "t.pi"
    spec.write_text(text)
    result = compile_file(str(spec))
    assert result.ok, [f"{d.code} {d.message}" for d in result.checked.diags]
    assert result.table is not None
    return result.table


def lower_unchecked(text: str) -> tuple[object, Diagnostics]:
    """Lower without the checks, to reach the errors lowering reports itself."""
    diags = Diagnostics()
    spec = parse(text, "t.pi", diags)
    program = build_program(spec, (), prelude_spec(diags, SourceMap()))
    return lower(program, diags, spec_text=text), diags


def test_passes_are_listed_in_one_place() -> None:
    assert PASSES == ("collect_interface", "resolve_calls", "assign_slots", "lower_processes",
                      "lower_automata", "assemble")


def test_states_are_named_after_their_definition(tmp_path: Path) -> None:
    t = lowered(tmp_path, "behavior Leader { Leader = 'drive . 'keep_dist . Leader }")
    b = t.behaviors["Leader"]
    assert [s.name for s in b.states] == ["Leader", "Leader.1", "Leader.2"]
    assert [type(s.op) for s in b.states] == [Command, Command, Call]
    assert b.states[2].op == Call(("Leader", "Leader"), ())
    assert all(s.line == 1 for s in b.states)


def test_shadowed_binders_get_slots_of_their_own(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Leader {
        Leader = (new x)(A(x) || 'x<x> . 0)
        A(x) = x(x) . 'x<x> . 0
    }""")
    a = t.behaviors["Leader"].definitions["A"]
    assert a.params == ("x",) and a.slots == ("x", "x.1")
    st = t.behaviors["Leader"].states
    assert st[a.entry].op == Recv(0, (1,), a.entry + 1)
    assert st[a.entry + 1].op == Send(1, (1,), a.entry + 2)
    assert isinstance(st[a.entry + 2].op, End)


def test_choice_match_fresh_and_literals(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Leader {
        Leader = (new a)(B(a, True) || 'a<T> . 0)
        B(a, v) = a(u) . u:[True => 'drive . 0, v => tau . 0, _ => 0] + tau . 0
    }""")
    b = t.behaviors["Leader"]
    d = b.definitions["B"]
    st = b.states
    sel = st[d.entry].op
    assert isinstance(sel, Select) and len(sel.branches) == 2
    assert isinstance(st[sel.branches[0]].op, Recv)
    assert isinstance(st[sel.branches[1]].op, Tau)
    m = st[st[sel.branches[0]].op.next].op
    assert isinstance(m, Match) and m.subject == 2
    assert [v for v, _ in m.arms] == [Lit(True), 1] and m.default is not None
    entry = st[b.definitions["Leader"].entry].op
    assert isinstance(entry, Fresh) and entry.slots == (0,)
    fork = st[entry.next].op
    assert isinstance(fork, Fork)
    assert st[fork.branches[0]].op == Call(("Leader", "B"), (0, Lit(True)))
    assert st[fork.branches[1]].op == Send(0, (Lit(True),), fork.branches[1] + 1)


def test_interface_kinds_resolve_free_names(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Joiner {
        Joiner = get_id(id) . (new z)('join_ok<z, id> . z(ok) . 'set_ldr<id> . 'align_start
                 . align_done . r(q) . 'b<q> . 0)
    }
    automaton J { initial M mode M { x' = g_x  y' = g_y
        on align_start -> N }
      mode N { x' = g_x  y' = g_y  when speed > 1.0 / align_done -> M } }
    role Joiner : J""")
    ops = [s.op for s in t.behaviors["Joiner"].states]
    assert [type(o).__name__ for o in ops] == [
        "Query", "Fresh", "Service", "Recv", "Command", "SigOut", "SigIn", "BRecv", "Bcast",
        "End"]
    assert ops[0] == Query("get_id", (0,), 1)
    assert ops[2] == Service("join_ok", 1, (0,), 3)
    assert ops[5] == SigOut("align_start", 6) and ops[6] == SigIn("align_done", 7)
    assert isinstance(ops[7], BRecv)
    assert t.behaviors["Joiner"].signals_out == ("align_start",)
    assert t.behaviors["Joiner"].signals_in == ("align_done",)
    assert t.interface["join_ok"] == "service" and t.interface["get_id"] == "query"


def test_replicated_call_guards_on_the_called_definitions_input(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Leader {
        Leader = (new x)('b<x> || !Listen(x))
        Listen(x) = x(y) . 0
    }""")
    b = t.behaviors["Leader"]
    rep = [s.op for s in b.states if isinstance(s.op, Replicate)]
    assert rep == [Replicate(b.definitions["Listen"].entry, ("Leader", "Listen"), (0,))]


def test_replicated_input_guards_on_its_own_state(tmp_path: Path) -> None:
    t = lowered(tmp_path, "behavior Leader { Leader = !r(x) . 'x<x> . 0 }")
    st = t.behaviors["Leader"].states
    assert st[0].op == Replicate(1) and st[1].op == BRecv((0,), 2)


def test_a_call_into_another_behavior_targets_its_entry(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Leader { Leader = 'drive . Other }
                            behavior Other { Other = 'keep_dist . Other }""")
    assert t.behaviors["Leader"].states[1].op == Call(("Other", "Other"), ())


def test_automaton_tables(tmp_path: Path) -> None:
    t = lowered(tmp_path, """behavior Leader { Leader = 'align_start . align_done . Leader }
    automaton A {
        param d: m = 2.5
        var L, L'
        initial M / L := ldr
        mode M { x' = f_x(L)  y' = g_y
                 on align_start when not speed > 3.0 / L' := L -> N priority 2
                 on align_start when speed > 9.0 / L' := L -> N priority 1 }
        mode N { x' = g_x  y' = f_y(L')
                 when |dist_x(L) - d| < 0.5 or speed == 0.0 / align_done -> M }
    }
    role Leader : A""")
    a = t.automata["A"]
    assert a.params["d"].default == 2.5 and a.params["d"].unit == "m"
    assert a.variables == ("L", "L'") and a.initial == "M"
    assert a.initial_resets == (("L", "ldr"),)
    m = a.modes["M"]
    assert m.longitudinal.law == "f_x" and m.longitudinal.args == ("L",)
    assert [tr.priority for tr in m.transitions] == [1, 2]       # firing order
    assert m.transitions[0].guard_text == "speed > 9.0"
    assert m.transitions[1].resets == (("L'", "L"),)
    assert m.transitions[1].guard_text == "not speed > 3.0"
    n = a.modes["N"].transitions[0]
    assert n.guard_text == "|dist_x(L) - d| < 0.5 or speed == 0.0"
    assert n.emits == ("align_done",) and a.inputs == ("align_start",)
    assert a.outputs == ("align_done",)
    from picc.runtime import StaticObservations, Vid

    lv = {"L": Vid(2), "L'": None}
    assert n.guard is not None
    assert n.guard(StaticObservations({"dist_x": 2.6, "speed": 5.0}), {"d": 2.5}, lv)
    assert not n.guard(StaticObservations({"dist_x": 3.6, "speed": 5.0}), {"d": 2.5}, lv)
    assert n.guard(StaticObservations({"dist_x": 9.0, "speed": 0.0}), {"d": 2.5}, lv)


def test_spec_hash_is_the_first_16_hex_of_sha256(tmp_path: Path) -> None:
    import hashlib

    text = "behavior Leader { Leader = 'drive . Leader }\n"
    t = lowered(tmp_path, text)
    assert t.spec_hash == hashlib.sha256(text.encode()).hexdigest()[:16]


AUTO = """behavior Leader {{ Leader = 'drive . Leader }}
automaton A {{ param d = 1.0  var L  initial M
    mode M {{ {flows}  when {guard} / align_done -> M }} }}
role Leader : A"""


@pytest.mark.parametrize(("text", "code"), [
    ("behavior Leader { Leader = !'drive . 0 }", "E0409"),
    ("behavior Leader { Leader = !A \n A = 'drive . 0 }", "E0409"),
    ("behavior Leader { Leader = 'drive . 0 + tau . 0 }", "E0408"),
    ("behavior Leader { Leader = 'nowhere . 0 }", "E0404"),
    ("behavior Leader { Leader = drive . 0 }", "E0403"),
    ("behavior Leader { Leader = Missing }", "E0401"),
    ("behavior Leader { Leader = A(T) \n A = 0 }", "E0402"),
    ("behavior Leader { Leader = 'b<zz> . 0 }", "E0405"),
    ("behavior Other { A = 0 }", "E0410"),
    ("behavior Leader { Leader = 'join_ok . 0 }", "E0406"),
    ("behavior Leader { Leader = 'join_ok<True> . 0 }", "E0406"),
    ("behavior Leader { Leader = (new x) 'align_start<x> . 0 }", "E0407"),
    (AUTO.format(flows="x' = g_x  y' = g_y", guard="foo > 1.0"), "E0411"),
    (AUTO.format(flows="x' = g_x  y' = g_y", guard="dist_x(M) > 1.0"), "E0412"),
    (AUTO.format(flows="z' = g_x  y' = g_y", guard="speed > 1.0"), "E0413"),
    (AUTO.format(flows="x' = g_x", guard="speed > 1.0"), "E0414"),
    ("behavior Leader { Leader = 0 } automaton A { mode M { x' = g_x  y' = g_y } }", "E0415"),
    ("behavior Leader { Leader = 0 } role Leader : Nowhere", "E0416"),
])
def test_lowering_reports_what_it_cannot_lower(text: str, code: str) -> None:
    table, diags = lower_unchecked(text)
    assert table is None
    assert code in [d.code for d in diags.errors()], [(d.code, d.message) for d in diags]


def test_lowering_a_spec_parsed_from_memory_hashes_its_ast() -> None:
    diags = Diagnostics()
    text = "behavior Leader { Leader = 'drive . Leader }"
    spec = parse(text, "<memory>", diags)
    program = build_program(spec, (), prelude_spec(diags, SourceMap()))
    a, b = lower(program, diags), lower(program, diags)
    assert a is not None and b is not None and a.spec_hash == b.spec_hash
    assert len(a.spec_hash) == 16
