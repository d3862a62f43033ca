"""Broken copies of the example never crash the checks or the graph writer."""

from __future__ import annotations

import random
from pathlib import Path

from hypothesis import HealthCheck, given, settings

from picc.check import run_checks
from picc.check.model import build_program
from picc.diagnostics import Diagnostics, SourceMap
from picc.driver import check_file, prelude_spec
from picc.graph import graphs
from picc.syntax.parser import parse

from .helpers import EXAMPLE
from .strategies import spec as random_spec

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


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_spec)
def test_random_automata_check_without_crashing(text: str) -> None:
    spec_text = "behavior Car {\n    Car = 'align_start . align_done . Car\n}\n" + text
    diags = Diagnostics()
    spec = parse(spec_text, "r.pi", diags)
    program = build_program(spec, (), prelude_spec(Diagnostics(), SourceMap()))
    run_checks(program, diags)                  # must not raise
    n_lines = spec_text.count("\n") + 1
    for d in diags:
        assert d.span.path == "r.pi" and 1 <= d.span.line <= n_lines, d
    if not diags.has_errors:
        graphs(program)


def test_a_signal_the_threads_send_after_a_role_change_is_no_dead_transition(
        tmp_path: Path) -> None:
    # robust.pi: a follower that takes over as the leader (`become LeaderHA`)
    # keeps its join sessions, whose `'align_start` reaches LeaderHA; its
    # `on align_start` is no transition that can never fire (W0301)
    from .helpers import check_text
    robust = Path(__file__).resolve().parents[2] / "examples" / "platoon" / "robust.pi"
    text = robust.read_text(encoding="utf-8")
    assert "W0301" not in {c for c, _, _ in check_text(tmp_path, text)}
    # a signal no behavior that may reach LeaderHA sends is still reported
    lone = text.replace("        on align_start -> Drive\n",
                        "        on align_start -> Drive\n        on relead -> Drive\n", 1)
    lone = lone.replace("'relead", "'abort")
    assert "W0301" in {c for c, _, _ in check_text(tmp_path, lone)}
