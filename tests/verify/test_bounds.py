"""The verifier's bounds: a memory bound stops the search with verdict
unknown (exit 2), and a progress report comes while it runs."""

from __future__ import annotations

import json

import pytest

from picc.cli.main import main
from picc.verify.explore import Options, Progress, default_memory_mb, rss_mb
from picc.verify.instance import parse_instance
from picc.verify.model import Model
from picc.verify.run import properties_for, run_verify

from .helpers import LOCKED, PLATOON, table

THREE = "Leader, Follower x3, Joiner@2, Joiner@3, Joiner@4"


def test_memory_bound_gives_unknown_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    # a bound below what the interpreter already holds: the first check stops it
    code = main(["verify", LOCKED, "--instance", THREE, "--max-memory", "1", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 2
    assert data["limit"] == "memory" and not data["complete"]
    assert {p["verdict"] for p in data["properties"]} == {"unknown"}
    assert data["states"] < 5877                  # the full state space has 5 877


def test_memory_bound_text_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", LOCKED, "--instance", THREE, "--max-memory", "1"]) == 2
    assert "memory bound reached" in capsys.readouterr().out


def test_generous_bound_changes_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", PLATOON, "--instance", "Leader, Follower x2, Joiner@2, Joiner@3",
                 "--max-memory", "100000", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["complete"] and data["limit"] is None and data["states"] == 599


def test_bad_bound_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", PLATOON, "--max-memory", "0"]) == 2
    assert "V0004" in capsys.readouterr().err


def test_default_bound_is_below_the_machine() -> None:
    mb = default_memory_mb()
    assert 256 <= mb and rss_mb() > 0


def test_progress_reports_states_rate_and_depth() -> None:
    seen: list[Progress] = []
    t = table(PLATOON)
    inst = parse_instance("Leader, Follower x2, Joiner@2, Joiner@3")
    props = properties_for(Model(t), inst, PLATOON, None, None)
    opts = Options(progress=seen.append, check_every=64, progress_every_s=0.0)
    report = run_verify(t, inst, props, opts, PLATOON)
    assert report.ok and report.result.states == 599
    assert len(seen) >= 5
    assert [p.states for p in seen] == sorted(p.states for p in seen)
    assert all(p.states_per_s > 0 and 0 < p.depth <= p.states and p.rss_mb > 0 for p in seen)
