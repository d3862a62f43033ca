"""``picc fmt``: printing then parsing gives the same AST (spans aside)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.cli.main import main
from picc.diagnostics import Span
from picc.fmt import format_spec
from picc.syntax import ast
from tests.frontend.ast_util import parse_ok, strip
from tests.frontend.corpus_util import good_files

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted(ROOT.glob("examples/**/*.pi")) + good_files() + sorted(
    (Path(__file__).parent / "fmt_cases").glob("*.pi")) + [ROOT / "picc" / "prelude" / "vehicle.pi"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_print_then_parse_gives_the_same_ast(path: Path) -> None:
    spec = parse_ok(path.read_text(encoding="utf-8"), str(path))
    printed = format_spec(spec)
    again = parse_ok(printed, "<printed>")
    assert strip(again) == strip(spec)
    assert format_spec(again) == printed        # canonical: printing is idempotent


def test_canonical_form_of_the_paper_behaviors() -> None:
    spec = parse_ok("behavior Joiner { Joiner = (new x)('b<x> | !Listen(x)) "
                    "Listen(x) = x(y) . y(id) . Check(y, id) Check(y,id)=(new z)('join_ok<z,id>.z(ok).0) }")
    assert format_spec(spec) == (
        "behavior Joiner {\n"
        "    Joiner       = (new x)('b<x> || !Listen(x))\n"
        "    Listen(x)    = x(y) . y(id) . Check(y, id)\n"
        "    Check(y, id) = (new z)('join_ok<z, id> . z(ok) . 0)\n"
        "}\n")


def test_constants_and_empty_objects_are_normalised() -> None:
    spec = parse_ok("behavior A { A = 'x<> . y() . v:[T => 0, F => 0] }")
    assert format_spec(spec) == "behavior A {\n    A = 'x . y . v:[True => 0, False => 0]\n}\n"


# ------------------------------------------------------- generated specs

S = Span("<gen>", 1, 1, 1, 1)
NAMES = st.sampled_from(["x", "y", "z", "b", "r", "get_id", "drive", "_u", "n1", "set_ldr"])
PNAMES = st.sampled_from(["A", "B", "Wait", "Rcv_Ldr", "X1", "Follower"])


def ident(s: st.SearchStrategy[str]) -> st.SearchStrategy[ast.Ident]:
    return s.map(lambda t: ast.Ident(t, S))


VALUES = st.one_of(ident(NAMES), st.booleans().map(lambda v: ast.Const(v, S)))
PREFIXES = st.one_of(
    st.builds(ast.Output, ident(NAMES), st.lists(VALUES, max_size=3).map(tuple), st.just(S)),
    st.builds(ast.Input, ident(NAMES), st.lists(ident(NAMES), max_size=3).map(tuple), st.just(S)),
    st.just(ast.Tau(S)),
    st.sampled_from(["2.0", "0.5", "1", "1e3", "0.25", "x", "-1"]).map(
        lambda t: ast.After(None if t == "x" else float(t), t, S)),
)


def _seq(p: ast.Prefix, body: ast.Process | None) -> ast.Seq:
    return ast.Seq(p, body if body is not None else ast.Nil(S, implicit=True), S)


def _call(name: ast.Ident, args: tuple[ast.Value, ...] | None) -> ast.Call:
    return ast.Call(name, args or (), S, has_parens=args is not None)


LEAVES = st.one_of(
    st.just(ast.Nil(S)),
    st.builds(_call, ident(PNAMES), st.none() | st.lists(VALUES, max_size=3).map(tuple)),
    st.builds(_seq, PREFIXES, st.none()),
)


def _extend(children: st.SearchStrategy[ast.Process]) -> st.SearchStrategy[ast.Process]:
    many = st.lists(children, min_size=2, max_size=3).map(tuple)
    arm = st.builds(ast.Arm, st.none() | VALUES, children, st.just(S))
    return st.one_of(
        st.builds(_seq, PREFIXES, children),
        st.builds(ast.Par, many, st.just(S)),
        st.builds(ast.Choice, many, st.just(S)),
        st.builds(ast.Repl, children, st.just(S)),
        st.builds(ast.Restrict, st.lists(ident(NAMES), min_size=1, max_size=2).map(tuple),
                  children, st.just(S)),
        st.builds(ast.Match, ident(NAMES), st.lists(arm, min_size=1, max_size=3).map(tuple),
                  st.just(S)),
    )


PROCESSES = st.recursive(LEAVES, _extend, max_leaves=12)


def _definition(name: ast.Ident, params: tuple[ast.Ident, ...] | None, body: ast.Process) -> ast.Definition:
    return ast.Definition(name, params or (), body, S, has_parens=params is not None)


DEFINITIONS = st.builds(_definition, ident(PNAMES),
                        st.none() | st.lists(ident(NAMES), max_size=3).map(tuple), PROCESSES)
BEHAVIORS = st.builds(ast.Behavior, ident(PNAMES), st.lists(DEFINITIONS, max_size=4).map(tuple),
                      st.just(S))
SPECS = st.builds(lambda items: ast.Spec("<gen>", tuple(items)), st.lists(BEHAVIORS, min_size=1, max_size=3))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(SPECS)
def test_generated_specs_round_trip(spec: ast.Spec) -> None:
    printed = format_spec(spec)
    assert strip(parse_ok(printed, "<printed>")) == strip(spec), printed


# ------------------------------------------------------------ the command


def test_fmt_prints_to_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fmt", str(ROOT / "examples/platoon/platoon.pi")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# The platoon protocol of Campbell")      # comments are kept
    assert "\nbehavior Leader {\n    Leader = 'drive . Leader\n}\n" in out
    assert "Joiner       = (new x)('b<x> || !Listen(x))" in out


def test_fmt_check_and_write(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "a.pi"
    spec.write_text("behavior A{A='drive.A}\n")
    assert main(["fmt", "--check", str(spec)]) == 1
    assert "not in canonical form" in capsys.readouterr().err
    assert main(["fmt", "--write", str(spec)]) == 0
    assert spec.read_text() == "behavior A {\n    A = 'drive . A\n}\n"
    assert main(["fmt", "--check", str(spec)]) == 0


def test_fmt_refuses_a_spec_with_syntax_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "bad.pi"
    spec.write_text("behavior A {\n    A = 'drive . . A\n}\n")
    assert main(["fmt", str(spec)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "bad.pi:2:18: error[E0001]" in captured.err
    assert main(["fmt", str(tmp_path / "missing.pi")]) == 2


def test_deepest_accepted_nesting_round_trips() -> None:
    text = "behavior A {\n    A = " + "!" * 990 + "r(x) . A\n    B = " + "tau . " * 990 + "A\n}\n"
    spec = parse_ok(text)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(20_000)       # strip() is a plain recursive test helper
    try:
        assert strip(parse_ok(format_spec(spec))) == strip(spec)
    finally:
        sys.setrecursionlimit(old)


def test_formatted_example_still_checks_clean(tmp_path: Path) -> None:
    from picc.driver import check_file
    out = tmp_path / "platoon.pi"
    out.write_text(format_spec(parse_ok((ROOT / "examples/platoon/platoon.pi").read_text())))
    result = check_file(str(out))
    assert result.ok and list(result.diags) == []
