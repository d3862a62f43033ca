"""The repository stands alone: nothing in it points at files outside it.

Every file git tracks (or, without git, every file under the root outside
hidden folders) is read as text; a reference to the design notes the project
was started from, or to the paper's source files, fails with the lines that
hold it.  The facts those notes held are in docs/ (sources.md, language.md,
semantics.md); the paper is cited by its title.
"""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# built from parts so that this file does not match itself
OUTSIDE = re.compile("|".join([
    "shared" + "/",
    "seed" + "/000_",
    r"figures/\w+_ha\." + "tex",
    r"\.\./" + "shared",
]))


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others",
                              "--exclude-standard"],
                             capture_output=True, check=True, timeout=60).stdout
        return [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.SubprocessError):
        found = []
        for dirpath, dirnames, filenames in os.walk(ROOT):
            dirnames[:] = [d for d in dirnames if not d.startswith(".")
                           and not d.endswith(".egg-info")]
            found += [Path(dirpath) / f for f in filenames]
        return found


def test_the_file_list_covers_the_repository() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in _tracked_files()}
    for expected in ("README.md", "docs/language.md", "picc/syntax/picc.lark",
                     "examples/platoon/platoon.pi", "tests/test_standalone.py"):
        assert expected in names


def test_no_reference_leaves_the_repository() -> None:
    hits = []
    for path in _tracked_files():
        if not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary files (PNG, BLF) hold no references
        for number, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert hits == [], "references outside the repository:\n" + "\n".join(hits)


def test_the_pattern_catches_what_it_is_for() -> None:
    for line in ("see " + "shared" + "/design/notation.md",
                 "`../" + "shared" + "/reference/can.md`",
                 "(figures/follow_ha." + "tex)"):
        assert OUTSIDE.search(line)
    assert not OUTSIDE.search("the medium shared by the vehicles")
