"""Reading the corpus: expected diagnostics stated in each file's header."""

from __future__ import annotations

import re
from pathlib import Path

CORPUS = Path(__file__).parent / "corpus"
EXPECT = re.compile(r"^#\s*expect:\s*([EFWS]\d{4})\s+(\d+):(\d+)\s*$", re.MULTILINE)


def expected(path: Path) -> set[tuple[str, int, int]]:
    """The ``# expect: CODE line:col`` lines of a corpus file."""
    text = path.read_bytes().decode("utf-8", errors="replace")
    return {(m.group(1), int(m.group(2)), int(m.group(3))) for m in EXPECT.finditer(text)}


def good_files() -> list[Path]:
    return sorted((CORPUS / "good").glob("*.pi"))


def bad_files() -> list[Path]:
    return sorted((CORPUS / "static_error").glob("*.pi"))
