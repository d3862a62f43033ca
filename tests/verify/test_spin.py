"""SPIN agrees with picc: for every spec of the verifier's test corpus, the
exported Promela model is checked by SPIN (``spin -a``, gcc, ``pan``) and its
verdict — errors found or not — is the verifier's.  A deadlock is SPIN's
invalid end state; a dropped signal or a vehicle with two committed threads
is an assertion violation."""

from __future__ import annotations

import os

import pytest

from picc.verify.instance import parse_instance
from picc.verify.promela import export_promela
from picc.verify.spin import available, run_spin

from .helpers import PLATOON, spec, table, verify

pytestmark = pytest.mark.skipif(not available(), reason="spin or gcc is not installed "
                                "(.ci/run installs Debian's spin package)")

SAFETY = ["no_deadlock", "exclusive_cooperation", "no_orphan_message"]
CORPUS = [
    (spec("handshake"), "Leader, Follower"),
    (spec("handshake"), "Leader, Follower x2"),
    (spec("crossed"), "Leader"),
    (spec("server"), "Leader"),
    (spec("loop"), "Leader, Follower x2"),
    (spec("dropped"), "Leader"),
    (spec("signals"), "Leader"),
    (spec("lockorder"), "Leader"),
    (spec("race"), "Leader"),
    (spec("gated"), "Leader"),
    (PLATOON, "Leader, Follower, Joiner"),
    (PLATOON, "Leader, Follower x2, Joiner@2 x2"),
]


@pytest.mark.parametrize("path,instance", CORPUS,
                         ids=[f"{os.path.basename(p)}[{i}]" for p, i in CORPUS])
def test_spin_agrees(path: str, instance: str, tmp_path: object) -> None:
    report = verify(path, instance, only=SAFETY)
    picc_fails = report.failed
    model = export_promela(table(path), parse_instance(instance))
    result = run_spin(model, str(tmp_path), timeout=300, optimise=False)
    assert result.kind != "out of memory", result.output[-2000:]
    assert result.errors >= 0, result.output[-2000:]
    assert (result.errors > 0) == picc_fails, (
        f"picc: {[(v.name, v.holds) for v in report.verdicts]}; spin: {result.kind}\n"
        + result.output[-1500:])
    failing = {v.name for v in report.verdicts if v.holds is False}
    if result.kind == "invalid end state":
        assert "no_deadlock" in failing
    if result.kind == "assertion":
        assert failing & {"exclusive_cooperation", "no_orphan_message"}
