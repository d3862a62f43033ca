"""Whatever file ``picc check`` is given, it answers with a diagnostic and
exit 1 or 2 -- never a traceback, never a hang."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from functools import lru_cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.check import run_checks
from picc.check.model import build_program
from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap
from picc.driver import prelude_spec
from picc.syntax import ast
from picc.syntax.parser import parse

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = (ROOT / "examples/platoon/platoon.pi").read_text(encoding="utf-8")
SECONDS = 20   # generous on a shared 2-core machine; a hang would be minutes


def _check(path: Path | str, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    start = time.monotonic()
    code = main(["check", *extra, str(path)])
    elapsed = time.monotonic() - start
    captured = capsys.readouterr()
    text = captured.err + captured.out
    assert elapsed < SECONDS, f"took {elapsed:.1f} s"
    assert "Traceback" not in text
    return code, text


def _write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    p = tmp_path / name
    if isinstance(data, str):
        p.write_text(data, encoding="utf-8")
    else:
        p.write_bytes(data)
    return p


CASES = {
    "empty": (b"", "E0011"),
    "binary": (bytes(range(256)) * 4, "F0004"),
    "not_utf8": ("behavior A {\n    A = 'drive . A\n}\n# caf\xe9\n".encode("latin-1"), "F0006"),
    "nested_parens_10000": (b"(" * 10_000 + b"0" + b")" * 10_000, "E0001"),
    "nested_bang_10000": (b"behavior A {\n    A = " + b"!" * 10_000 + b"'drive . A\n}\n", "E0005"),
    "prefix_chain_10000": (b"behavior A {\n    A = " + b"'drive . " * 10_000 + b"A\n}\n", "E0005"),
    "nested_par_10000": (b"behavior A {\n    A = " + b"(tau || " * 10_000 + b"A"
                         + b")" * 10_000 + b"\n}\n", "E0005"),
    "identifier_100000": (b"behavior A {\n    A = '" + b"d" * 100_000 + b" . A\n}\n", "E0006"),
    "random_garbage": (b"}{)(=>||++..!!''<<>>::[[]]" * 1000, "E0001"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_file_gets_a_diagnostic(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data, code = CASES[name]
    path = _write(tmp_path, f"{name}.pi", data)
    rc, text = _check(path, capsys)
    assert rc == 1
    assert f"error[{code}]" in text


def test_parens_around_a_valid_process_are_fine(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "parens.pi", "behavior A {\n    A = " + "(" * 10_000 + "'drive . A"
                  + ")" * 10_000 + "\n}\n")
    rc, text = _check(path, capsys)
    assert rc == 0, text


def test_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, text = _check(tmp_path, capsys)
    assert rc == 1 and "error[F0002]" in text


def test_named_pipe_is_refused_without_blocking(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "spec.pi"
    os.mkfifo(fifo)   # nobody writes to it: reading would block forever
    rc, text = _check(fifo, capsys)
    assert rc == 1 and "error[F0007]" in text


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, text = _check(tmp_path / "nope.pi", capsys)
    assert rc == 2 and "error[F0001]" in text


def test_fifty_megabytes_is_refused_by_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    block = ("behavior A {\n    A = 'drive . A\n}\n" * 1000).encode()
    path = tmp_path / "huge.pi"
    with path.open("wb") as f:
        while f.tell() < 50_000_000:
            f.write(block)
    rc, text = _check(path, capsys)
    assert rc == 1 and "error[F0005]" in text


def test_unreadable_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os
    if os.geteuid() != 0:
        path = _write(tmp_path, "locked.pi", "behavior A { A = 0 }")
        path.chmod(0)
    elif Path("/proc/self/mem").exists():
        path = Path("/proc/self/mem")     # root reads any file, but this one fails with EIO
    else:
        pytest.skip("no way to make an unreadable file here")
    rc, text = _check(path, capsys)
    assert rc == 1 and "error[F0003]" in text


def test_json_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "j.pi", "behavior A {\n    A = 'drve . A\n}\n")
    rc, text = _check(path, capsys, "--format", "json")
    assert rc == 1
    [d] = json.loads(text)
    assert {"code", "severity", "message", "path", "line", "column", "end_line",
            "end_column"} <= set(d)
    assert (d["code"], d["severity"], d["line"], d["column"], d["end_line"], d["end_column"]) == (
        "E0104", "error", 2, 10, 2, 14)
    assert d["path"] == str(path) and "did you mean `drive`?" in d["message"]


def test_json_format_ok_is_an_empty_list(capsys: pytest.CaptureFixture[str]) -> None:
    rc, text = _check(ROOT / "examples/platoon/platoon.pi", capsys, "--format", "json")
    assert rc == 0 and json.loads(text) == []


def test_text_rendering_has_source_line_and_caret(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path, "t.pi", "behavior A {\n    A = 'drive . Wait\n    Wait(y) = y . A\n}\n")
    rc, text = _check(path, capsys)
    assert rc == 1
    assert f"{path}:2:18: error[E0106]: `Wait` takes 1 argument (y), but this call gives 0" in text
    assert "2 |     A = 'drive . Wait\n  | " + " " * 17 + "^^^^\n" in text
    assert f"= note: `Wait` is defined here ({path}:3:5)" in text


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check"]) == 2
    assert main(["fmt", "--check", "--write", "x.pi"]) == 2
    assert main([]) == 2
    capsys.readouterr()


def test_subprocess_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "empty.pi", b"")
    proc = subprocess.run([sys.executable, "-m", "picc", "check", str(path)], check=False, cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "error[E0011]" in proc.stderr and "Traceback" not in proc.stderr


def test_subprocess_deep_and_long(tmp_path: Path) -> None:
    path = _write(tmp_path, "deep.pi", b"behavior A {\n    A = " + b"!" * 10_000 + b"'drive . A\n"
                  b"    B = '" + b"x" * 100_000 + b"\n}\n")
    proc = subprocess.run([sys.executable, "-m", "picc", "check", str(path)], check=False, cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "error[E0005]" in proc.stderr and "error[E0006]" in proc.stderr
    assert "Traceback" not in proc.stderr


# ------------------------------------------- the front end never raises


@lru_cache(maxsize=1)
def _prelude() -> ast.Spec:
    return prelude_spec(Diagnostics(), SourceMap())


def _front_end(text: str) -> Diagnostics:
    diags = Diagnostics()
    spec = parse(text, "<fuzz>", diags)
    program = build_program(spec, (), _prelude())
    run_checks(program, diags)
    return diags


@st.composite
def mutated(draw: st.DrawFn) -> str:
    text = EXAMPLE
    alphabet = "()[]{}<>'.!|+:=,_#\n \tabxyzABT0"
    for _ in range(draw(st.integers(1, 8))):
        op = draw(st.sampled_from(["delete", "insert", "swap", "cut"]))
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        if op == "delete":
            text = text[:i] + text[i + 1:]
        elif op == "insert":
            text = text[:i] + draw(st.sampled_from(alphabet)) + text[i:]
        elif op == "swap" and i + 1 < len(text):
            text = text[:i] + text[i + 1] + text[i] + text[i + 2:]
        elif op == "cut":
            j = draw(st.integers(i, min(len(text), i + 200)))
            text = text[:i] + text[j:]
    return text


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_example_only_gives_diagnostics(text: str) -> None:
    _assert_well_formed(_front_end(text))


def _assert_well_formed(diags) -> None:
    """Nothing raised, and every diagnostic has a code and a real position."""
    assert all(d.code[0] in "EFW" and d.span.line >= 1 and d.span.column >= 1 for d in diags)


@settings(max_examples=150, deadline=None)
@given(st.text(max_size=300))
def test_random_text_only_gives_diagnostics(text: str) -> None:
    _assert_well_formed(_front_end(text))


PIECES = st.sampled_from(["behavior", "A", "B", "{", "}", "(", ")", "=", "'", "x", "y", ".",
                          "||", "+", "!", "new", "tau", "after", "2.0", "0", ":", "[", "]", "=>", ",", "<",
                          ">", "True", "_", "b", "r", "\n", "get_id", "drive", "interface",
                          "command", "automaton", "mode", "role", "import", '"f.pi"'])


@settings(max_examples=200, deadline=None)
@given(st.lists(PIECES, max_size=60))
def test_token_soup_only_gives_diagnostics(pieces: list[str]) -> None:
    _assert_well_formed(_front_end(" ".join(pieces)))
