"""Helpers for the automata, interfaces and roles tests."""

from __future__ import annotations

import re
from pathlib import Path

from picc.driver import check_file

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "platoon" / "platoon.pi"
CORPUS = Path(__file__).resolve().parent / "corpus"
EXPECT = re.compile(r"^# expect: ([EWF][0-9]{4}) ([0-9]+):([0-9]+)\s*$", re.MULTILINE)
# the codes this area owns: what a corpus case must match exactly
OWN = re.compile(r"^[EW]0[23][0-9]{2}$")


def diagnostics(path: Path) -> list[tuple[str, int, int]]:
    """(code, line, column) of every diagnostic in the file itself, in source order."""
    result = check_file(str(path))
    return [(d.code, d.span.line, d.span.column) for d in result.diags.sorted()
            if d.span.path == str(path)]


def expected(path: Path) -> list[tuple[str, int, int]]:
    text = path.read_text(encoding="utf-8")
    return sorted(((c, int(l), int(k)) for c, l, k in EXPECT.findall(text)),
                  key=lambda t: (t[1], t[2], t[0]))


def check_text(tmp_path: Path, text: str, name: str = "spec.pi") -> list[tuple[str, int, int]]:
    """Check spec text written to a file under ``tmp_path``: [(code, line, col)]."""
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return diagnostics(p)
