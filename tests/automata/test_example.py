"""The paper's three automata in examples/platoon/platoon.pi: they parse,
check clean, give the paper's signal lists, and edits produce diagnostics."""

from __future__ import annotations

from pathlib import Path

from picc.cli.main import main
from picc.driver import check_file
from picc.syntax import ast

from .helpers import EXAMPLE, check_text


def _example() -> str:
    return EXAMPLE.read_text(encoding="utf-8")


def _line_of(text: str, needle: str) -> int:
    for i, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


def test_three_automata_parse_and_check_clean() -> None:
    result = check_file(str(EXAMPLE))
    assert result.ok, [d.code for d in result.diags]
    assert list(result.diags) == []
    prog = result.program
    assert prog is not None
    assert sorted(prog.automata) == ["FollowerHA", "JoinerHA", "LeaderHA"]
    follower = prog.automata["FollowerHA"]
    assert [m.name.text for m in follower.modes] == ["Follow", "MakeSpace", "MergeStart"]
    assert follower.initial is not None and follower.initial.mode.text == "Follow"
    assert [(r.target.text, r.source.text) for r in follower.initial.resets] == [("L", "ldr")]
    make_space = follower.modes[1]
    assert [(f.variable.text, f.law.text, tuple(a.text for a in f.args))
            for f in make_space.flows] == [("x", "f_x", ("L",)), ("y", "f_y", ("L'",))]
    guard = make_space.transitions[0].guard
    assert isinstance(guard, ast.Compare) and isinstance(guard.left, ast.Abs)
    joiner = prog.automata["JoinerHA"]
    last = joiner.modes[-1].transitions[-1]
    assert last.become and last.target.text == "FollowerHA"
    assert {p.name.text: (p.unit, p.default.value) for p in joiner.params} == {
        "d_x": ("m", 10.0), "eps_x": ("m", 0.5), "d_y": ("m", 0.0), "eps_y": ("m", 0.2)}
    assert {b: r.automaton.text for b, r in prog.roles.items()} == {
        "Leader": "LeaderHA", "Follower": "FollowerHA", "Joiner": "JoinerHA"}


def test_explain_roles_gives_the_papers_signal_lists(capsys) -> None:
    assert main(["check", "--explain-roles", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    blocks = {b.splitlines()[0]: b for b in out.split("role ")[1:]}
    assert "Inputs: none; Outputs: none" in blocks["Leader : LeaderHA"]
    assert "Inputs: align_start, merge_done; Outputs: align_done" in blocks["Follower : FollowerHA"]
    joiner = blocks["Joiner : JoinerHA"]
    assert "Inputs: align_start, merge_start; Outputs: align_done, merge_done" in joiner
    assert "continues as Follower" in joiner and "JoinerHA becomes FollowerHA" in joiner


def test_explain_roles_is_derived_not_fixed(tmp_path: Path, capsys) -> None:
    """Add a signal on both sides: the printed lists follow."""
    text = _example().replace(
        "signal align_start", "signal align_start").replace(
        "Follow           = 'keep_dist . Follow",
        "Follow           = 'keep_dist . merge_start . Follow").replace(
        "        on align_start / L' := L, L := ldr -> MakeSpace",
        "        on align_start / L' := L, L := ldr -> MakeSpace\n"
        "        when dist_x(L) < 0.5 * d_x / merge_start -> Follow")
    p = tmp_path / "platoon.pi"
    p.write_text(text, encoding="utf-8")
    main(["check", "--explain-roles", str(p)])
    out = capsys.readouterr().out
    assert "Inputs: align_start, merge_done; Outputs: align_done, merge_start" in out


def test_swapping_a_signal_direction_is_a_direction_mismatch(tmp_path: Path) -> None:
    text = _example()
    old = "Align(y)         = 'align_start . align_done . 'y . Wait(y)"
    assert old in text
    swapped = text.replace(old, "Align(y)         = align_start . 'align_done . 'y . Wait(y)")
    line = _line_of(swapped, "Align(y)         = align_start")
    col_in = swapped.splitlines()[line - 1].index("align_start") + 1
    col_out = swapped.splitlines()[line - 1].index("align_done") + 1
    got = check_text(tmp_path, swapped)
    assert ("E0312", line, col_in) in got
    assert ("E0312", line, col_out) in got
    # the automaton's transitions on align_start / its align_done now find no partner
    assert [c for c, _, _ in got if c.startswith("E")] == ["E0312", "E0312"]


def test_deleting_a_transition_reports_the_signal_and_the_mode(tmp_path: Path) -> None:
    text = _example()
    old = "        on merge_done -> Follow\n"
    assert text.count(old) == 1
    cut = text.replace(old, "")
    got = check_text(tmp_path, cut)
    wait_line = _line_of(cut, "Wait(y)          = y . 'merge_done")
    col = cut.splitlines()[wait_line - 1].index("merge_done") + 1
    assert ("E0310", wait_line, col) in got


def test_deleting_the_alignment_transition(tmp_path: Path) -> None:
    text = _example()
    old = "        when |dist_x(L) - d_x| < eps_x / align_done -> MergeStart\n"
    assert text.count(old) == 1
    cut = text.replace(old, "")
    got = check_text(tmp_path, cut)
    align = _line_of(cut, "Align(y)         = 'align_start . align_done")
    col = cut.splitlines()[align - 1].index("align_done") + 1
    assert ("E0311", align, col) in got             # the Follower waits in vain
    merge_start = _line_of(cut, "mode MergeStart")
    assert ("W0201", merge_start, 10) in got        # MergeStart is now unreachable


def test_removing_the_become_breaks_the_role_change(tmp_path: Path) -> None:
    text = _example()
    old = "/ merge_done -> become FollowerHA"
    cut = text.replace(old, "/ merge_done -> Drive")
    got = check_text(tmp_path, cut)
    line = _line_of(cut, "Merge(y)     = 'merge_start . merge_done . 'y . Follower")
    col = cut.splitlines()[line - 1].index("Follower") + 1
    assert ("E0313", line, col) in got


def test_become_without_the_continuation(tmp_path: Path) -> None:
    text = _example()
    cut = text.replace("Merge(y)     = 'merge_start . merge_done . 'y . Follower",
                       "Merge(y)     = 'merge_start . merge_done . 'y . Joiner")
    got = check_text(tmp_path, cut)
    line = _line_of(cut, "-> become FollowerHA")
    col = cut.splitlines()[line - 1].index("FollowerHA") + 1
    assert ("E0314", line, col) in got


def test_a_role_bound_twice_or_missing(tmp_path: Path) -> None:
    text = _example().replace("role Leader   : LeaderHA\n", "")
    got = check_text(tmp_path, text + "role Joiner : FollowerHA\n")
    assert ("E0309", _line_of(text, "behavior Leader"), 10) in got
    assert ("E0308", len(text.splitlines()) + 1, 6) in got


def test_docs_show_the_prelude_verbatim() -> None:
    from .helpers import ROOT

    prelude = (ROOT / "picc" / "prelude" / "vehicle.pi").read_text(encoding="utf-8")
    assert prelude in (ROOT / "docs" / "automata.md").read_text(encoding="utf-8")


def test_docs_list_every_code() -> None:
    import re

    from .helpers import ROOT, expected
    from .test_corpus import CASES

    docs = (ROOT / "docs" / "automata.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^\| ([EW]0[23][0-9]{2}) \|", docs, re.MULTILINE))
    pinned = {c for case in CASES for c, _, _ in expected(case) if c[1:3] in ("02", "03")}
    assert listed == pinned


def test_automata_in_an_imported_file(tmp_path: Path, capsys) -> None:
    """The automata may live in a file of their own, imported by the spec."""
    text = _example()
    head, tail = text.split("# ---------------------------------------------------------------- automata")
    automata, roles = tail.split("# ------------------------------------------------------------------- roles")
    (tmp_path / "automata.pi").write_text(automata, encoding="utf-8")
    main_pi = tmp_path / "main.pi"
    main_pi.write_text('import "automata.pi"\n' + head + roles, encoding="utf-8")
    assert main(["check", "--explain-roles", str(main_pi)]) == 0
    assert "Inputs: align_start, merge_done; Outputs: align_done" in capsys.readouterr().out
    assert main(["graph", str(main_pi), "-o", str(tmp_path / "g")]) == 0
    assert (tmp_path / "g" / "JoinerHA.automaton.dot").is_file()
    (tmp_path / "automata.pi").write_text(automata.replace("-> Follow\n", "-> Folow\n"),
                                          encoding="utf-8")
    result = check_file(str(main_pi))
    assert [(d.code, d.span.path) for d in result.diags] == [
        ("E0205", str(tmp_path / "automata.pi"))]


def test_diagnostics_page_has_every_code() -> None:
    import re

    from .helpers import ROOT, expected
    from .test_corpus import CASES

    page = (ROOT / "docs" / "diagnostics.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^### ([EW]0[23][0-9]{2}) ", page, re.MULTILINE))
    pinned = {c for case in CASES for c, _, _ in expected(case) if c[1:3] in ("02", "03")}
    assert listed == pinned


def test_explain_roles_marks_a_one_sided_signal(tmp_path: Path, capsys) -> None:
    text = _example().replace("        on merge_done -> Follow\n", "")
    p = tmp_path / "cut.pi"
    p.write_text(text, encoding="utf-8")
    assert main(["check", "--explain-roles", str(p)]) == 1
    captured = capsys.readouterr()
    assert "Inputs: align_start, merge_done (behavior only); Outputs: align_done" in captured.out
    assert "error[E0310]" in captured.err


def test_docs_show_the_real_explain_roles_output(capsys) -> None:
    from .helpers import ROOT

    main(["check", "--explain-roles", str(EXAMPLE)])
    out = capsys.readouterr().out
    assert out and out in (ROOT / "docs" / "automata.md").read_text(encoding="utf-8")
