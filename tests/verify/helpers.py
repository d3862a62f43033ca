"""Shared by the verifier's tests: load a spec, verify an instance."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from typing import Any

from picc.diagnostics import Diagnostics
from picc.runtime.ir import ProgramTable
from picc.verify.explore import Options
from picc.verify.gen import Generated, RandomChooser, generate
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.run import Report, load_table, properties_for, run_verify

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SPECS = os.path.join(ROOT, "tests", "verify", "specs")
PLATOON = os.path.join(ROOT, "examples", "platoon", "platoon.pi")
LOCKED = os.path.join(ROOT, "examples", "platoon", "platoon_locked.pi")


def spec(name: str) -> str:
    return os.path.join(SPECS, name + ".pi")


CORPUS_INSTANCE = "# corpus instance:"


def corpus_instance(path: str) -> str:
    """The instance the corpus-wide tests (reductions, dead choices, crash)
    verify a spec on: ``Leader, Follower x2`` where it has followers, else
    ``Leader`` -- or what a line ``# corpus instance: ...`` of the spec says
    (a spec whose follower is a whole protocol, a second one of which would
    cost minutes without the reduction, and adds no case)."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith(CORPUS_INSTANCE):
                return line[len(CORPUS_INSTANCE):].strip()
    return "Leader, Follower x2" if "Follower" in table(path).behaviors else "Leader"


def generated_specs(tmp_path: object, seeds: Iterable[int],
                    **kw: Any) -> Iterator[tuple[str, Generated]]:
    """The generator's specs for ``seeds`` (``kw`` to :func:`generate`) that
    load, each written to ``tmp_path`` first: its path and what was generated."""
    for seed in seeds:
        g = generate(RandomChooser(seed), **kw)
        path = os.path.join(str(tmp_path), f"g{seed}.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        if load_table(path, Diagnostics())[0] is not None:
            yield path, g


def table(path: str) -> ProgramTable:
    d = Diagnostics()
    t, _ = load_table(path, d)
    assert t is not None, [x.message for x in d]
    return t


def verify(path: str, instance: str, *, only: list[str] | None = None, symmetry: bool = True,
           por: bool = True, props: str | None = None, services: str = "rule",
           faults: frozenset[str] = frozenset(), max_states: int | None = None) -> Report:
    t = table(path)
    inst = parse_instance(instance)
    ps = properties_for(Model(t), inst, path, props, only, faults)
    opts = Options(symmetry=symmetry, por=por, services=services, faults=faults)
    if max_states is not None:
        opts.max_states = max_states
    return run_verify(t, inst, ps, opts, path)


def verdicts(report: Report) -> dict[str, bool | None]:
    return {v.name: v.holds for v in report.verdicts}


def lengths(report: Report) -> dict[str, int]:
    return {v.name: len(v.steps) for v in report.verdicts if v.holds is False}
