"""The reductions change no verdict: partial-order reduction and symmetry,
each on or off (``--no-por``, ``--no-symmetry``), give every property the
same verdict -- on the whole verify corpus (with and without faults) and on
generated specs (picc.verify.gen, drawn by hypothesis so that a failure
shrinks), among them endless command loops beside threads that wait (an
inert thread's steps are stuttering with the reduction off as they are with
it on, where the thread is frozen: tests/verify/specs/loopwait.pi)."""

from __future__ import annotations

import glob
import os
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.diagnostics import Diagnostics
from picc.verify.differential import REDUCTIONS, compare_reductions
from picc.verify.gen import Generated, RandomChooser, generate, hypothesis_chooser
from picc.verify.instance import parse_instance
from picc.verify.run import load_table

from .helpers import LOCKED, PLATOON, SPECS, corpus_instance, spec, table

SPECS_N = int(os.environ.get("PICC_REDUCTION_SPECS", "150"))
CORPUS = sorted(glob.glob(os.path.join(SPECS, "*.pi")) + glob.glob(os.path.join(SPECS, "timed", "*.pi")))


def _instance(path: str) -> str:
    return corpus_instance(path)


def _agree(path: str, instance: str, faults: frozenset[str]) -> dict[str, dict[str, bool | None]]:
    out, bad = compare_reductions(table(path), parse_instance(instance), faults, name=path)
    assert not bad, (path, instance, sorted(faults), bad)
    assert set(out) == set(REDUCTIONS)
    return out


@pytest.mark.parametrize("faults", ["", "loss,crash"])
@pytest.mark.parametrize("path", CORPUS, ids=[os.path.relpath(p, SPECS) for p in CORPUS])
def test_reductions_agree_on_the_corpus(path: str, faults: str) -> None:
    _agree(path, _instance(path), frozenset(f for f in faults.split(",") if f))


@pytest.mark.parametrize("path,instance", [(PLATOON, "Leader, Follower, Joiner"),
                                           (LOCKED, "Leader, Follower, Joiner")])
def test_reductions_agree_on_the_platoon_protocols(path: str, instance: str) -> None:
    out = _agree(path, instance, frozenset())
    assert all(v is not None for got in out.values() for v in got.values())


@pytest.mark.parametrize("path", [spec("loopwait"), spec("timed/loopwait_timed")])
def test_a_command_loop_beside_a_waiting_thread_deadlocks_with_every_reduction(path: str) -> None:
    # before, --no-por let the loop's steps go on from state to state, never
    # saw a terminal state and said no_deadlock holds
    out = _agree(path, "Leader", frozenset())
    assert {got["no_deadlock"] for got in out.values()} == {False}
    if "no_stuck_thread" in out["default"]:
        assert {got["no_stuck_thread"] for got in out.values()} == {False}


def test_the_generator_puts_command_loops_beside_waiting_threads(tmp_path: object) -> None:
    # the class the reductions disagreed on: a loop beside a thread that
    # waits for ever (no_deadlock fails with every reduction)
    deadlocked = 0
    for seed in range(80):
        g = generate(RandomChooser(seed), depth=3, size=5, faults=False)
        if "command loop" not in g.features:
            continue
        path = os.path.join(str(tmp_path), f"g{seed}.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        out = _agree(path, g.instance, frozenset())
        deadlocked += out["no-por"]["no_deadlock"] is False
    assert deadlocked >= 3


@st.composite
def specs(draw: st.DrawFn) -> Generated:
    return generate(hypothesis_chooser(draw), depth=3, size=5)


@settings(max_examples=SPECS_N, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(specs())
def test_reductions_agree_on_generated_specs(g: Generated) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "g.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        t, _ = load_table(path, Diagnostics())
        assert t is not None, g.text
        _, bad = compare_reductions(t, parse_instance(g.instance), g.faults, max_states=5000)
    assert not bad, (g.text, g.instance, sorted(g.faults), bad)
