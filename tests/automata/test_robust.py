"""Broken copies of the example never crash the checks or the graph writer."""

from __future__ import annotations

import random
from pathlib import Path

from picc.driver import check_file
from picc.graph import graphs

from .helpers import EXAMPLE

AUTOMATA_START = "# ---------------------------------------------------------------- automata"


def _mutants(n: int) -> list[str]:
    text = EXAMPLE.read_text(encoding="utf-8")
    head, tail = text.split(AUTOMATA_START)
    lines = tail.splitlines()
    rng = random.Random(3)
    words = sorted({w for line in lines for w in line.split()})
    out = []
    for _ in range(n):
        ls = list(lines)
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(ls))
            kind = rng.random()
            if kind < 0.4:
                del ls[i]
            elif kind < 0.7:
                ls.insert(i, ls[rng.randrange(len(ls))])
            else:
                parts = ls[i].split()
                if parts:
                    parts[rng.randrange(len(parts))] = rng.choice(words)
                    ls[i] = "    " + " ".join(parts)
        out.append(head + AUTOMATA_START + "\n".join(ls) + "\n")
    return out


def test_mutated_automata_give_diagnostics_not_crashes(tmp_path: Path) -> None:
    p = tmp_path / "m.pi"
    changed = 0
    for text in _mutants(80):
        p.write_text(text, encoding="utf-8")
        result = check_file(str(p))          # must not raise
        if list(result.diags):
            changed += 1
        if result.program is not None:
            graphs(result.program)            # nor may drawing what was read
    assert changed > 40
