"""``picc fmt`` keeps comments where they were: own-line and end-of-line,
on every shipped spec and on the places a comment can sit."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.diagnostics import Diagnostics
from picc.fmt import format_spec
from picc.fmt_comments import comments
from picc.syntax import ast
from picc.syntax.parser import parse
from tests.frontend.ast_util import parse_ok, strip
from tests.frontend.test_fmt import SPECS

ROOT = Path(__file__).resolve().parents[2]


def _parses(path: Path) -> bool:
    diags = Diagnostics()
    parse(path.read_text(encoding="utf-8"), str(path), diags)
    return not any(d.code.startswith(("E00", "F0")) for d in diags if d.severity.value == "error")


# every .pi the repository ships that parses (static-error specs parse too)
SHIPPED = [p for p in sorted(ROOT.glob("**/*.pi"))
           if ".venv" not in p.parts and "out" not in p.parts and _parses(p)]


def fmt(text: str) -> str:
    return format_spec(parse_ok(text), text)


def _next_word(text: str, line: int) -> str:
    """The first word after ``line`` that is not in a comment."""
    rest = "\n".join(re.sub(r"#.*", "", ln) for ln in text.splitlines()[line:])
    m = re.search(r"[A-Za-z_'][\w']*|[{}=]", rest)
    return m.group() if m else ""


def _code_before(text: str, line: int) -> str:
    """The first word of the code on a line that ends with a comment."""
    m = re.match(r"\s*([A-Za-z_'|}][\w']*)", text.splitlines()[line - 1])
    return m.group(1) if m else ""


def test_the_shipped_specs_are_all_found() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in SHIPPED}
    assert "examples/platoon/platoon.pi" in names
    assert "picc/prelude/vehicle.pi" in names
    assert len(SHIPPED) >= 40
    assert sum(bool(comments(p.read_text())) for p in SHIPPED) >= 20


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_comment_of_a_shipped_spec_survives_in_place(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    out = fmt(text)
    assert strip(parse_ok(out)) == strip(parse_ok(text))
    assert fmt(out) == out                                   # idempotent
    before, after = comments(text), comments(out)
    assert [c.text for c in after] == [c.text for c in before]
    for b, a in zip(before, after):
        assert a.end_of_line == b.end_of_line, (b, a)
        if b.end_of_line:                                    # ends the same node's line
            assert _code_before(out, a.line) == _code_before(text, b.line), (b, a)
        else:                                                # precedes the same node
            assert _next_word(out, a.line) == _next_word(text, b.line), (b, a)


def test_own_line_comments_at_every_level() -> None:
    src = (
        "# header\n"
        "\n"
        "# about A\n"
        "behavior A {\n"
        "  # first\n"
        "  A = 'x . A\n"
        "  # last, before the brace\n"
        "}\n"
        "automaton H {\n"
        "    # the mode\n"
        "    initial D\n"
        "    mode D {\n"
        "        x' = g_x\n"
        "        # end of mode\n"
        "    }\n"
        "}\n"
        "# the end\n")
    assert fmt(src) == (
        "# header\n"
        "\n"
        "# about A\n"
        "behavior A {\n"
        "    # first\n"
        "    A = 'x . A\n"
        "    # last, before the brace\n"
        "}\n"
        "\n"
        "automaton H {\n"
        "    # the mode\n"
        "    initial D\n"
        "    mode D {\n"
        "        x' = g_x\n"
        "        # end of mode\n"
        "    }\n"
        "}\n"
        "# the end\n")


def test_end_of_line_comments_stay_on_their_line_and_align() -> None:
    src = ("behavior A {   # the block\n"
           "    A = 'x . B   # a\n"
           "    B = 'y . A # b\n"
           "    Long_name = 0\n"
           "}  # closed\n"
           "role A : H # the role\n")
    assert fmt(src) == ("behavior A {  # the block\n"
                        "    A         = 'x . B  # a\n"
                        "    B         = 'y . A  # b\n"
                        "    Long_name = 0\n"
                        "}  # closed\n"
                        "\n"
                        "role A : H  # the role\n")


def test_a_definition_over_several_lines_keeps_its_comments() -> None:
    src = ("behavior A {\n"
           "    A = 'x .      # sends x\n"
           "        'y . A    # then y\n"
           "    B = 0\n"
           "}\n")
    out = fmt(src)
    assert out == ("behavior A {\n"
                   "    A = 'x . 'y . A  # sends x\n"
                   "    # then y\n"
                   "    B = 0\n"
                   "}\n")
    assert fmt(out) == out


def test_hash_in_an_import_path_is_not_a_comment() -> None:
    src = 'import "a#b.pi"  # the other file\nbehavior A { A = 0 }\n'
    out = fmt(src)
    assert out.startswith('import "a#b.pi"  # the other file\n')
    assert [c.text for c in comments(out)] == ["# the other file"]


def test_blank_lines_around_comments_are_kept_once() -> None:
    src = ("behavior A {\n"
           "    A = 0\n"
           "\n\n"
           "    # section two\n"
           "\n"
           "    B = 0\n"
           "}\n")
    assert fmt(src) == "behavior A {\n    A = 0\n\n    # section two\n\n    B = 0\n}\n"


def test_without_the_source_no_comment_is_printed() -> None:
    assert "#" not in format_spec(parse_ok("# c\nbehavior A { A = 0 } # d\n"))


def test_fmt_write_keeps_the_comments_of_the_file(tmp_path: Path) -> None:
    spec = tmp_path / "s.pi"
    spec.write_text("# mine\nbehavior  A {A='x.A}   # keep me\n", encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "picc", "fmt", "--write", str(spec)],
                         check=False, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert spec.read_text() == "# mine\nbehavior A {  # keep me\n    A = 'x . A\n}\n"
    check = subprocess.run([sys.executable, "-m", "picc", "fmt", "--check", str(spec)],
                           check=False, capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stderr


# ------------------------------------------- comments anywhere in generated specs


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(SPECS, st.data())
def test_comments_anywhere_in_a_generated_spec_survive(spec: object, data: st.DataObject) -> None:
    assert isinstance(spec, ast.Spec)
    lines = format_spec(spec).splitlines()
    marks = data.draw(st.lists(st.tuples(st.integers(0, len(lines)), st.booleans()),
                               max_size=6))
    out_lines = list(lines)
    for n, (at, eol) in enumerate(sorted(marks, reverse=True)):
        if eol and at < len(out_lines) and out_lines[at].strip():
            out_lines[at] += f"  # e{n}"
        else:
            out_lines.insert(at, f"# o{n}")
    text = "\n".join(out_lines) + "\n"
    out = fmt(text)
    assert strip(parse_ok(out)) == strip(spec)
    assert [c.text for c in comments(out)] == [c.text for c in comments(text)]
    assert fmt(out) == out


def test_signal_lines_stay_as_written_with_their_comments() -> None:
    src = ("interface ramp extends vehicle {\n"
           "    signal open_gap, gap_open  # the host's\n"
           "    signal go, merged          # the merger's\n"
           "    command honk\n"
           "    signal a\n"
           "    signal b\n"
           "}\n")
    out = fmt(src)
    assert out == src
    # several declared on one line stay on one line
    assert "signal x, y, z\n" in fmt("interface i {\n    signal x, y, z\n}\n")
