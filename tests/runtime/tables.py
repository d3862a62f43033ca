"""examples/platoon/platoon.pi lowered by hand, faithfully, to the state
tables of picc.runtime.ir — so the runtime's tests do not depend on the
lowering pass (tests also run on picc.lower's output when it exists).
"""

from __future__ import annotations

from picc.runtime.ir import (
    AutomatonTable,
    Bcast,
    BRecv,
    Call,
    Command,
    End,
    Fork,
    Fresh,
    LawRef,
    Lit,
    Match,
    ModeTable,
    ParamInfo,
    ProgramTable,
    Query,
    Recv,
    Replicate,
    Send,
    Service,
    SigIn,
    SigOut,
    TransitionTable,
)

from .asm import NEXT, Asm

TRUE = Lit(True)


def leader() -> Asm:
    a = Asm("Leader")
    a.define("Leader", [], [], 11)
    a.op(Command("drive", (), NEXT), 11)
    a.op(Call(("Leader", "Leader"), ()), 11)
    return a


def follower() -> Asm:
    a = Asm("Follower")
    a.signals_out = ["align_start", "merge_done"]
    a.signals_in = ["align_done"]
    F = "Follower"
    a.define("Wait", ["y"], [], 15)
    a.op(Recv(a.v("y"), (), NEXT), 15)
    a.op(SigOut("merge_done", NEXT), 15)
    a.op(End(), 15)
    a.define("Align", ["y"], [], 16)
    a.op(SigOut("align_start", NEXT), 16)
    a.op(SigIn("align_done", NEXT), 16)
    a.op(Send(a.v("y"), (), NEXT), 16)
    a.op(Call((F, "Wait"), (a.v("y"),)), 16)
    a.define("Rcv_Ldr", ["y"], ["nldr"], 17)
    a.op(Recv(a.v("y"), (a.v("nldr"),), NEXT), 17)
    a.op(Command("set_ldr", (a.v("nldr"),), NEXT), 17)
    a.op(Call((F, "Align"), (a.v("y"),)), 17)
    a.define("Send_Ldr", ["y"], ["ldr"], 18)
    a.op(Query("get_ldr", (a.v("ldr"),), NEXT), 18)
    a.op(Send(a.v("y"), (a.v("ldr"),), NEXT), 18)
    a.op(Call((F, "Rcv_Ldr"), (a.v("y"),)), 18)
    a.define("Respond", ["y", "flag"], [], 19)
    a.op(Match(a.v("flag"), ((TRUE, a.label("t")),), None), 19)
    a.op(Call((F, "Send_Ldr"), (a.v("y"),)), 19, label="t")
    a.define("Ident", ["y"], ["id", "flag"], 20)
    a.op(Query("get_id", (a.v("id"),), NEXT), 20)
    a.op(Send(a.v("y"), (a.v("id"),), NEXT), 20)
    a.op(Recv(a.v("y"), (a.v("flag"),), NEXT), 20)
    a.op(Call((F, "Respond"), (a.v("y"), a.v("flag"))), 20)
    a.define("Cooperate", [], ["x", "y"], 21)
    a.op(Replicate(NEXT), 21)
    a.op(BRecv((a.v("x"),), NEXT), 21)
    a.op(Fresh((a.v("y"),), NEXT), 21)
    a.op(Send(a.v("x"), (a.v("y"),), NEXT), 21)
    a.op(Call((F, "Ident"), (a.v("y"),)), 21)
    a.define("Follow", [], [], 22)
    a.op(Command("keep_dist", (), NEXT), 22)
    a.op(Call((F, "Follow"), ()), 22)
    a.define("Follower", [], [], 23)
    a.op(Fork((a.label("l"), a.label("r"))), 23)
    a.op(Call((F, "Follow"), ()), 23, label="l")
    a.op(Call((F, "Cooperate"), ()), 23, label="r")
    return a


def joiner() -> Asm:
    a = Asm("Joiner")
    a.signals_out = ["align_start", "merge_start"]
    a.signals_in = ["align_done", "merge_done"]
    J = "Joiner"
    a.define("Merge", ["y"], [], 27)
    a.op(SigOut("merge_start", NEXT), 27)
    a.op(SigIn("merge_done", NEXT), 27)
    a.op(Send(a.v("y"), (), NEXT), 27)
    a.op(Call(("Follower", "Follower"), ()), 27)
    a.define("Wait", ["y"], ["id"], 28)
    a.op(Query("get_id", (a.v("id"),), NEXT), 28)
    a.op(Send(a.v("y"), (a.v("id"),), NEXT), 28)
    a.op(Recv(a.v("y"), (), NEXT), 28)
    a.op(Call((J, "Merge"), (a.v("y"),)), 28)
    a.define("Align", ["y"], [], 29)
    a.op(SigOut("align_start", NEXT), 29)
    a.op(SigIn("align_done", NEXT), 29)
    a.op(Call((J, "Wait"), (a.v("y"),)), 29)
    a.define("Rcv_Ldr", ["y"], ["ldr"], 30)
    a.op(Recv(a.v("y"), (a.v("ldr"),), NEXT), 30)
    a.op(Command("set_ldr", (a.v("ldr"),), NEXT), 30)
    a.op(Call((J, "Align"), (a.v("y"),)), 30)
    a.define("Ans", ["y", "ok"], [], 31)
    a.op(Send(a.v("y"), (a.v("ok"),), NEXT), 31)
    a.op(Match(a.v("ok"), ((TRUE, a.label("t")),), None), 31)
    a.op(Call((J, "Rcv_Ldr"), (a.v("y"),)), 31, label="t")
    a.define("Check", ["y", "id"], ["z", "ok"], 32)
    a.op(Fresh((a.v("z"),), NEXT), 32)
    a.op(Service("join_ok", a.v("z"), (a.v("id"),), NEXT), 32)
    a.op(Recv(a.v("z"), (a.v("ok"),), NEXT), 32)
    a.op(Call((J, "Ans"), (a.v("y"), a.v("ok"))), 32)
    a.define("Listen", ["x"], ["y", "id"], 33)
    a.op(Recv(a.v("x"), (a.v("y"),), NEXT), 33)
    a.op(Recv(a.v("y"), (a.v("id"),), NEXT), 33)
    a.op(Call((J, "Check"), (a.v("y"), a.v("id"))), 33)
    listen_entry = a.defs["Listen"].entry
    a.define("Joiner", [], ["x"], 34)
    a.op(Fresh((a.v("x"),), NEXT), 34)
    a.op(Fork((a.label("b"), a.label("l"))), 34)
    a.op(Bcast((a.v("x"),), NEXT), 34, label="b")
    a.op(End(), 34)
    a.op(Replicate(listen_entry, (J, "Listen"), (a.v("x"),)), 34, label="l")
    return a


def _near(name: str, target: str, tol: str):
    """``|name(L) - target| < tol`` as a guard."""
    return lambda obs, p, lv: abs(obs.observe(name, lv["L"]) - p[target]) < p[tol]


def _tr(line, signal, target, *, guard=None, guard_text="", resets=(), emits=(), become=False):
    return TransitionTable(line, signal, guard, guard_text, tuple(resets), tuple(emits), target,
                           become, 0)


def automata() -> dict[str, AutomatonTable]:
    m = "m"
    leader_ha = AutomatonTable(
        "LeaderHA", {}, (), "Drive", (),
        {"Drive": ModeTable("Drive", 45, LawRef("g_x", ()), LawRef("g_y", ()), ())},
        (), (), 43)
    follower_ha = AutomatonTable(
        "FollowerHA", {"d_x": ParamInfo(10.0, m), "eps_x": ParamInfo(0.5, m)}, ("L", "L'"),
        "Follow", (("L", "ldr"),),
        {
            "Follow": ModeTable("Follow", 56, LawRef("f_x", ("L",)), LawRef("f_y", ("L",)), (
                _tr(59, "align_start", "MakeSpace", resets=(("L'", "L"), ("L", "ldr"))),)),
            "MakeSpace": ModeTable("MakeSpace", 61, LawRef("f_x", ("L",)), LawRef("f_y", ("L'",)), (
                _tr(64, None, "MergeStart", guard=_near("dist_x", "d_x", "eps_x"),
                    guard_text="|dist_x(L) - d_x| < eps_x", emits=("align_done",)),)),
            "MergeStart": ModeTable("MergeStart", 66, LawRef("f_x", ("L",)), LawRef("f_y", ("L'",)),
                                    (_tr(69, "merge_done", "Follow"),)),
        },
        ("align_start", "merge_done"), ("align_done",), 51)
    joiner_ha = AutomatonTable(
        "JoinerHA", {"d_x": ParamInfo(10.0, m), "eps_x": ParamInfo(0.5, m),
                     "d_y": ParamInfo(0.0, m), "eps_y": ParamInfo(0.2, m)}, ("L",),
        "Drive", (),
        {
            "Drive": ModeTable("Drive", 80, LawRef("g_x", ()), LawRef("g_y", ()), (
                _tr(83, "align_start", "InitiateJoin", resets=(("L", "ldr"),)),)),
            "InitiateJoin": ModeTable("InitiateJoin", 85, LawRef("f_x", ("L",)), LawRef("g_y", ()), (
                _tr(88, None, "WaitForSpace", guard=_near("dist_x", "d_x", "eps_x"),
                    guard_text="|dist_x(L) - d_x| < eps_x", emits=("align_done",)),)),
            "WaitForSpace": ModeTable("WaitForSpace", 90, LawRef("f_x", ("L",)), LawRef("g_y", ()),
                                      (_tr(93, "merge_start", "Merge"),)),
            "Merge": ModeTable("Merge", 95, LawRef("f_x", ("L",)), LawRef("f_y", ("L",)), (
                _tr(98, None, "FollowerHA", guard=_near("dist_y", "d_y", "eps_y"),
                    guard_text="|dist_y(L) - d_y| < eps_y", emits=("merge_done",),
                    become=True),)),
        },
        ("align_start", "merge_start"), ("align_done", "merge_done"), 73)
    return {"LeaderHA": leader_ha, "FollowerHA": follower_ha, "JoinerHA": joiner_ha}


INTERFACE = {
    "drive": "command", "keep_dist": "command", "set_ldr": "command",
    "get_id": "query", "get_ldr": "query", "join_ok": "service", "check_join": "service",
    "align_start": "signal", "align_done": "signal", "merge_start": "signal",
    "merge_done": "signal",
}


def platoon() -> ProgramTable:
    behaviors = {b.behavior: b.build() for b in (leader(), follower(), joiner())}
    return ProgramTable(behaviors, automata(),
                        {"Leader": "LeaderHA", "Follower": "FollowerHA", "Joiner": "JoinerHA"},
                        dict(INTERFACE), "examples/platoon/platoon.pi", "hand-lowered")
