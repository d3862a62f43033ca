"""The front end's hardened classes (issue 16): one line-splitting rule,
diagnostics that never point outside the file, integer literals kept exactly
by ``picc fmt``, paths longer than the file system allows in every command and
in imports, properties files that are not text."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap, render, split_lines
from picc.driver import check_file
from picc.fmt import format_spec
from picc.syntax.parser import parse

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples/platoon/platoon.pi"

# what str.splitlines splits at but picc does not, and what picc splits at
NOT_LINE_ENDS = ["\f", "\v", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"]
LINE_ENDS = ["\n", "\r\n", "\r"]


def _diagnose(text: str, path: str = "t.pi") -> tuple[Diagnostics, SourceMap]:
    diags = Diagnostics()
    sources = SourceMap()
    sources.add(path, text)
    parse(text, path, diags)
    return diags, sources


def _assert_inside(text: str, diags: Diagnostics, sources: SourceMap, path: str = "t.pi") -> None:
    n = max(len(split_lines(text)), 1)
    for d in diags:
        if d.span.path != path:
            continue
        assert 1 <= d.span.line <= n, (d, n)
        shown = sources.line(path, d.span.line)
        assert shown is not None or text == "", d
        assert 1 <= d.span.column <= len(shown or "") + 1, (d, shown)


def test_split_lines_is_one_rule() -> None:
    assert split_lines("a\nb\r\nc\rd\n") == ["a", "b", "c", "d"]
    for ch in NOT_LINE_ENDS:
        assert split_lines(f"a{ch}b\nc") == [f"a{ch}b", "c"]
    assert split_lines("") == [] and split_lines("x") == ["x"] and split_lines("\n\n") == ["", ""]


@pytest.mark.parametrize("end", LINE_ENDS)
def test_line_ends_count_as_the_lexer_counts(end: str) -> None:
    text = end.join(["behavior A {", "    A = 'drive $ A", "}", ""])
    diags, sources = _diagnose(text)
    [d] = [d for d in diags if d.code == "E0002"]
    assert (d.span.line, d.span.column) == (2, 16)
    assert sources.line("t.pi", 2) == "    A = 'drive $ A"
    assert "2 |     A = 'drive $ A" in render(d, sources)


@pytest.mark.parametrize("ch", NOT_LINE_ENDS)
def test_other_separators_are_not_line_ends(ch: str) -> None:
    """The caret's line is the reported one; the character is shown as one
    replacement column so the caret stays under it."""
    text = f"behavior A {{\n    A = 'drive {ch} $ A\n}}\n"
    diags, sources = _diagnose(text)
    assert diags.items, text
    d = diags.items[0]
    assert d.span.line == 2
    out = render(d, sources).splitlines()
    gutter = next(i for i, ln in enumerate(out) if ln.startswith("2 | "))
    line, caret = out[gutter], out[gutter + 1]
    assert ch not in line and "\ufffd" in line
    col = caret.index("^") - len("  | ")
    assert line[len("2 | ") + col] == line[len("2 | "):][d.span.column - 1]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(["behavior A {", "automaton B {", "mode M {", "  A = 'drive .",
                                 "  A = ", "}", "{", "initial M", "param p = 1", "  x' = f",
                                 "when x > 1 -> M", "role A : B", "A(", ")", "'", "$", ""]),
                min_size=1, max_size=40),
       st.sampled_from(LINE_ENDS + NOT_LINE_ENDS))
def test_no_diagnostic_points_outside_the_file(lines: list[str], end: str) -> None:
    text = end.join(lines)
    diags, sources = _diagnose(text)
    _assert_inside(text, diags, sources)


def test_too_many_errors_points_inside_a_short_file() -> None:
    # an unclosed automaton full of errors: recovery appends closing braces
    text = "automaton A {\n  mode M {\n  x' = \n  when -> \n  when when\n  mode"
    diags, sources = _diagnose(text)
    _assert_inside(text, diags, sources)
    many = "automaton A {\n" + "  mode M { when -> }\n" * 200
    diags, sources = _diagnose(many)
    assert any(d.code == "E0009" for d in diags)
    _assert_inside(many, diags, sources)


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=0, max_value=10**40))
def test_fmt_keeps_integer_literals(n: int) -> None:
    text = (f"automaton A {{\n    param k = {n}\n    initial M\n    mode M {{\n        x' = g_x\n"
            f"        when speed > {n} -> M priority {n}\n    }}\n}}\n")
    diags = Diagnostics()
    spec = parse(text, "t.pi", diags)
    assert not diags.has_errors, diags.items
    out = format_spec(spec)
    assert out.count(str(n)) == 3, out
    assert f"priority {n}\n" in out


# ------------------------------------------------------------------ paths

LONG = "x" * 300 + ".pi"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    cap = capsys.readouterr()
    text = cap.err + cap.out
    assert "Traceback" not in text
    return code, text


@pytest.mark.parametrize("argv", [
    ["check", "{p}"], ["fmt", "{p}"], ["fmt", "--check", "{p}"], ["compile", "{p}", "-o", "{tmp}"],
    ["graph", "{p}"], ["verify", "{p}"], ["export", "--promela", "{p}", "-o", "{tmp}/x.pml"], ["can", "decode", "{p}", "--dbc", "{p}"], ["can", "msc", "{p}"],
])
def test_a_path_longer_than_a_file_name_is_a_usage_error(argv: list[str], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    long = str(tmp_path / LONG)
    code, text = _run(capsys, *(a.format(p=long, tmp=tmp_path) for a in argv))
    assert code == 2, text
    assert f"{long}:1:1: error[F0008]: the path is too long for this system" in text


def test_a_path_longer_than_path_max(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    deep = str(tmp_path / "/".join(["d" * 200] * 30) / "s.pi")     # each part fits, the whole does not
    code, text = _run(capsys, "check", deep)
    assert code == 2 and ("error[F0008]" in text or "error[F0001]" in text), text


@pytest.mark.parametrize("name", ["x" * 256 + ".pi", "y" * 1000 + ".pi"])
def test_an_import_longer_than_a_file_name(name: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "main.pi"
    spec.write_text(f'import "{name}"\n' + EXAMPLE.read_text(encoding="utf-8"), encoding="utf-8")
    checked = check_file(str(spec))
    [d] = [d for d in checked.diags if d.code == "E0010"]
    assert d.span.line == 1 and "the path is too long for this system" in d.message


def test_a_path_through_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    code, text = _run(capsys, "check", str(f / "s.pi"))
    assert code == 2 and "error[F0001]: no such file (a part of the path is not a folder)" in text


@pytest.mark.parametrize("props, why", [
    (None, "this is a binary file, not a properties file"),
    ("/dev/zero", "is not a regular file"),
    ("{tmp}", "is a directory, not a properties file"),
    ("{tmp}/" + "p" * 300, "the path is too long"),
])
def test_verify_props_that_are_not_a_text_file(props: str | None, why: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    if props is None:
        binary = tmp_path / "bin.props"
        binary.write_bytes(b"property p: always \x00\x01\x02" * 100)
        props = str(binary)
    code, text = _run(capsys, "verify", str(EXAMPLE), "--props", props.format(tmp=tmp_path))
    assert code == 2 and "error[V0003]" in text and why in text, text


def test_verify_props_too_large_is_refused_before_reading(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "big.props"
    with big.open("wb") as f:
        f.truncate(2 * 1024 * 1024)           # sparse: nothing is written
    code, text = _run(capsys, "verify", str(EXAMPLE), "--props", str(big))
    assert code == 2 and re.search(r"picc reads properties files of at most 1 MiB", text), text
