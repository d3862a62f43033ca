"""Differential testing: small random well-formed specs (picc.verify.gen,
drawn by hypothesis so that a failure shrinks) verified by picc and by SPIN,
property by property -- timeouts and --faults loss,crash included; on a
violation SPIN's trail must be a path of picc's model.  Each spec gets a pan
of its own (a batch's pan carries every model's globals in its state vector,
so its runs slow down with the batch's size more than its one compile saves),
pan's depth is 20 000 steps (its stack is allocated up front) and each pan run
at most 1 s of CPU; the bench (bench/bench_differential.py) runs thousands."""

from __future__ import annotations

import os
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.diagnostics import Diagnostics
from picc.verify.differential import compare_batch
from picc.verify.explore import Options
from picc.verify.gen import Generated, generate, hypothesis_chooser
from picc.verify.instance import parse_instance
from picc.verify.run import load_table
from picc.verify.spin import available

pytestmark = pytest.mark.skipif(not available(), reason="spin or gcc is not installed "
                                "(.ci/run installs Debian's spin package)")

# 200 specs (about 30 s of CPU with tcc building pan, 100 s with gcc -O0's
# 0.45-0.8 s a build; the rest pan runs and trails); PICC_DIFFERENTIAL_SPECS
# sets another number
SPECS_N = int(os.environ.get("PICC_DIFFERENTIAL_SPECS", "200"))
OUTCOMES: list[bool] = []          # per spec: compared (not skipped over the caps)


@st.composite
def specs(draw: st.DrawFn) -> Generated:
    return generate(hypothesis_chooser(draw), depth=3, size=5)


def test_generator_makes_well_formed_specs_with_every_feature(tmp_path: object) -> None:
    from picc.verify.gen import RandomChooser
    seen: set[str] = set()
    for seed in range(60):
        g = generate(RandomChooser(seed))
        path = os.path.join(str(tmp_path), f"g{seed}.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        d = Diagnostics()
        t, _ = load_table(path, d)
        assert t is not None, (g.text, [x.message for x in d])
        seen |= g.features
    assert seen >= {"name passing", "fresh", "replication", "choice", "match", "broadcast",
                    "locks", "timeouts", "fault loss", "fault crash"}


@settings(max_examples=SPECS_N, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(specs())
def test_picc_and_spin_agree_on_generated_specs(g: Generated) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "g.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        t, _ = load_table(path, Diagnostics())
        assert t is not None, g.text
        (oc,) = compare_batch([(path, t, parse_instance(g.instance), g.faults)],
                              os.path.join(d, "pan"), timeout=60,
                              options=Options(max_states=5000), memlim_mb=64, cpu_s=1)
    assert not oc.mismatches, (g.text, g.instance, sorted(g.faults), oc.mismatches)
    OUTCOMES.append(not oc.skipped)


def test_most_generated_specs_were_compared() -> None:
    # runs after the test above (file order): a generator whose specs are
    # mostly over the caps would compare nothing while every example passes
    if len(OUTCOMES) < SPECS_N:
        pytest.skip("the differential test did not run in this session")
    assert sum(OUTCOMES) >= len(OUTCOMES) * 3 // 4, (sum(OUTCOMES), len(OUTCOMES))
