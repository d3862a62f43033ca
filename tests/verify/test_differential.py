"""Differential testing: small random well-formed specs (picc.verify.gen,
drawn by hypothesis so that a failure shrinks) verified by picc and by SPIN,
property by property; on a violation SPIN's trail must be a path of picc's
model.  Specs are checked in batches (one pan for 25 specs) to stay within
CI's time; the bench (bench/bench_differential.py) runs thousands."""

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

BATCH = 25
# 50 specs in the suite (about a minute of CPU); issue 14 asks for 200 in CI's
# time, which the batches do not reach yet -- PICC_DIFFERENTIAL_BATCHES=8 runs
# them, bench/bench_differential.py runs thousands
BATCHES = int(os.environ.get("PICC_DIFFERENTIAL_BATCHES", "2"))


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
                    "locks"}


@settings(max_examples=BATCHES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(specs(), min_size=BATCH, max_size=BATCH))
def test_picc_and_spin_agree_on_generated_specs(batch: list[Generated]) -> None:
    with tempfile.TemporaryDirectory() as d:
        items = []
        for k, g in enumerate(batch):
            path = os.path.join(d, f"g{k}.pi")
            with open(path, "w", encoding="utf-8") as f:
                f.write(g.text)
            t, _ = load_table(path, Diagnostics())
            assert t is not None, g.text
            items.append((path, t, parse_instance(g.instance)))
        outcomes = compare_batch(items, os.path.join(d, "pan"), timeout=120,
                                 options=Options(max_states=5000), memlim_mb=256)
    bad = [(g.text, g.instance, oc.mismatches) for g, oc in zip(batch, outcomes)
           if oc.mismatches]
    assert not bad, bad[0]
    compared = sum(1 for oc in outcomes if not oc.skipped)
    assert compared >= BATCH * 3 // 4, [oc.skipped for oc in outcomes if oc.skipped]
