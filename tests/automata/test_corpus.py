"""The corpus: each file pins the codes and positions picc must report.

``# expect: CODE line:col`` header lines list every automaton, interface and
role diagnostic (codes E02xx, W02xx, E03xx, W03xx) of the file, all found in
one run; ``good_*.pi`` files expect none and no error at all.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .helpers import CORPUS, OWN, diagnostics, expected

CASES = sorted(CORPUS.glob("*.pi"))


def test_corpus_is_there() -> None:
    assert len([c for c in CASES if not c.name.startswith("good_")]) >= 20


@pytest.mark.parametrize("case", CASES, ids=[c.stem for c in CASES])
def test_case(case: Path) -> None:
    got = diagnostics(case)
    want = expected(case)
    wanted_codes = {c for c, _, _ in want}
    mine = [d for d in got if OWN.match(d[0]) or d[0] in wanted_codes]
    assert sorted(mine, key=lambda t: (t[1], t[2], t[0])) == want
    if case.name.startswith("good_"):
        assert not [d for d in got if d[0].startswith("E")], got


def test_every_code_has_a_case() -> None:
    """Each code of docs is exercised by some corpus file."""
    seen = {c for case in CASES for c, _, _ in expected(case)}
    codes = {f"E02{n:02d}" for n in range(1, 28)} | {f"E03{n:02d}" for n in range(1, 15)}
    codes |= {"W0201", "W0202", "W0203", "W0301", "W0302", "W0303"}
    assert codes - seen == set()
