"""The corpus: good specs check clean; each bad spec gives exactly the
diagnostics its header states (code and line:col), no more, no fewer."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from picc.driver import check_file
from tests.frontend.corpus_util import CORPUS, bad_files, expected, good_files

DOCS = Path(__file__).resolve().parents[2] / "docs" / "diagnostics.md"


@pytest.mark.parametrize("path", good_files(), ids=lambda p: p.name)
def test_good_spec_has_no_diagnostics(path: Path) -> None:
    result = check_file(str(path))
    assert [f"{d.code} {d.span.line}:{d.span.column} {d.message}" for d in result.diags] == []
    assert result.ok


@pytest.mark.parametrize("path", bad_files(), ids=lambda p: p.name)
def test_bad_spec_has_exactly_the_expected_diagnostics(path: Path) -> None:
    want = expected(path)
    assert want, f"{path.name} states no `# expect:` line"
    result = check_file(str(path))
    got = {(d.code, d.span.line, d.span.column) for d in result.diags}
    assert got == want, "\n".join(f"{d.code} {d.span.line}:{d.span.column} {d.message}"
                                  for d in result.diags.sorted())
    assert len(result.diags) == len(want), "a diagnostic is reported twice"
    assert result.ok == all(code.startswith("W") for code, _, _ in want)


def _process_codes() -> set[str]:
    """Every code the front end (issue 2) emits, read from its sources."""
    root = Path(__file__).resolve().parents[2] / "picc"
    files = [root / "driver.py", root / "paths.py", root / "syntax" / "parser.py"]
    files += [p for p in (root / "check").glob("*.py")]
    codes: set[str] = set()
    for f in files:
        codes |= set(re.findall(r"\"((?:F00|E00|E01|W01)\d\d)\"", f.read_text()))
    return codes


def test_every_front_end_code_has_a_bad_case() -> None:
    covered = {code for p in bad_files() for code, _, _ in expected(p)}
    covered |= {"F0001", "F0002", "F0003", "F0004", "F0005", "F0006", "F0007",
                "F0008"} & _file_cases()
    missing = _process_codes() - covered
    assert not missing, f"codes with no corpus case: {sorted(missing)}"


def _file_cases() -> set[str]:
    """File errors are exercised by tests/frontend/test_bad_input.py and
    test_hardening.py, not the corpus."""
    text = "".join((Path(__file__).parent / name).read_text()
                   for name in ("test_bad_input.py", "test_hardening.py"))
    return set(re.findall(r"(?:error\[|\")(F000\d)[\]\"]", text))


def test_every_front_end_code_is_documented() -> None:
    text = DOCS.read_text(encoding="utf-8")
    documented = set(re.findall(r"^### ([EFW]\d{4})\b", text, re.MULTILINE))
    missing = _process_codes() - documented
    assert not missing, f"codes not in docs/diagnostics.md: {sorted(missing)}"


def test_corpus_is_not_empty() -> None:
    assert len(good_files()) >= 3 and len(bad_files()) >= 15, CORPUS
