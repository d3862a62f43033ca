"""``picc verify`` and ``picc export --promela`` on the command line."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from picc.cli.main import main

from .helpers import PLATOON, spec


def test_verify_holds_exit_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower"]) == 0
    out = capsys.readouterr().out
    assert "no_deadlock: holds" in out and "states" in out and "MB" in out


def test_verify_fails_exit_1_with_counterexample(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower x2"]) == 1
    out = capsys.readouterr().out
    assert "no_deadlock: FAILS" in out
    assert "counterexample to no_deadlock (7 steps)" in out
    assert "handshake.pi:5" in out                   # spec line of the broadcast
    assert "bcast 'b<c1.1>" in out and "o~" in out    # the chart's broadcast row


def test_verify_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", spec("dropped"), "--instance", "Leader", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    verdicts = {p["name"]: p["verdict"] for p in data["properties"]}
    assert verdicts["no_orphan_message"] == "fails"
    assert data["states"] > 0 and data["transitions"] >= 0 and "max_rss_mb" in data


@pytest.mark.parametrize("argv,code,needle", [
    (["verify", PLATOON, "--instance", "Leader,,"], 2, "V0001"),
    (["verify", PLATOON, "--instance", "Leader, Pilot"], 2, "V0002"),
    (["verify", PLATOON, "--property", "nope"], 2, "V0003"),
    (["verify", "no/such/file.pi"], 2, "F0001"),
    (["export", "--promela", PLATOON, "--instance", "Leader, Pilot"], 2, "V0002"),
])
def test_usage_errors(argv: list[str], code: int, needle: str,
                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == code
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_export_promela(tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    out = f"{tmp_path}/m.pml"
    assert main(["export", "--promela", PLATOON, "--instance", "Leader, Follower, Joiner",
                 "-o", out]) == 0
    with open(out, encoding="utf-8") as f:
        text = f.read()
    assert "proctype B_Follower" in text and "chan pool[NPOOL]" in text
    assert "cc ! " in text and "bc_elig[_pid] ->" in text      # a listener's take


def test_export_carries_a_broadcast_input_in_a_choice(tmp_path: object) -> None:
    # robust.pi's membership loop waits on `r(x, who) + leader_lost`: exported
    # as the choice's take of a broadcast, beside the signal's option
    out = f"{tmp_path}/m.pml"
    robust = os.path.join(os.path.dirname(PLATOON), "robust.pi")
    assert main(["export", "--promela", robust, "--instance", "Follower, Joiner",
                 "-o", out]) == 0
    with open(out, encoding="utf-8") as f:
        text = f.read()
    take = [ln for ln in text.splitlines() if ln.startswith("S") and ":: atomic { bc_elig[_pid] ->" in ln]
    assert take and all("bc_elig[_pid] == 0" in ln for ln in take)   # the other options wait


def test_a_counterexample_names_the_file_of_each_line(tmp_path, capsys) -> None:
    """An automaton (or behavior) from an imported file: its lines are that
    file's, and the counterexample says so (it named the importing spec)."""
    (tmp_path / "cars.pi").write_text(
        "interface i extends vehicle {\n    signal go, done\n}\n\n"
        "automaton A {\n    initial M\n    mode M {\n        x' = g_x\n        y' = g_y\n"
        "        on go -> N\n    }\n    mode N {\n        x' = g_x\n        y' = g_y\n"
        "        when speed > 1 / done -> M\n    }\n}\n", encoding="utf-8")
    main_spec = tmp_path / "main.pi"
    # waiting for a broadcast nobody sends: the run that ends there passes the guard
    main_spec.write_text('import "cars.pi"\n\nbehavior B {\n    B = \'go . done . r(y) . 0\n}\n\n'
                         "role B : A\n", encoding="utf-8")
    assert main(["verify", str(main_spec), "--instance", "B", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    steps = [s for p in doc["properties"] for s in p["counterexample"]]
    guard = next(s for s in steps if s["behavior"] == "" and "becomes true" in s["text"])
    assert guard["path"].endswith("cars.pi") and guard["line"] == 15
    assert all(s["path"].endswith("main.pi") for s in steps if s["behavior"] == "B")
    assert main(["verify", str(main_spec), "--instance", "B"]) == 1
    out = capsys.readouterr().out
    assert "cars.pi:15 " in out and "main.pi:4 " in out


def test_counterexample_file_holds_each_failing_property(tmp_path: object,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = f"{tmp_path}/cx.json"
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower x2",
                 "--counterexample", out]) == 1
    data = json.loads(Path(out).read_text(encoding="utf-8"))
    assert data["instance"] == "1:Leader, 2:Follower, 3:Follower" and data["faults"] == []
    assert [c["name"] for c in data["counterexamples"]] == ["no_deadlock", "no_orphan_message"]
    steps = data["counterexamples"][0]["counterexample"]
    assert len(steps) == 7 and steps[0]["step"] == 1
    assert steps[0]["text"].startswith("'b<c1.1> broadcast") and steps[0]["line"] == 5
    # the same steps as --json prints
    capsys.readouterr()
    main(["verify", spec("handshake"), "--instance", "Leader, Follower x2", "--json"])
    shown = json.loads(capsys.readouterr().out)["properties"]
    assert steps == next(p for p in shown if p["name"] == "no_deadlock")["counterexample"]


def test_counterexample_file_of_a_spec_that_holds_is_empty(tmp_path: object) -> None:
    out = f"{tmp_path}/cx.json"
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower", "--faults",
                 "crash", "--property", "exclusive_cooperation", "--counterexample", out]) == 0
    data = json.loads(Path(out).read_text(encoding="utf-8"))
    assert data["counterexamples"] == [] and data["faults"] == ["crash"]


def test_counterexample_file_that_cannot_be_written_is_v0006(
        tmp_path: object, capsys: pytest.CaptureFixture[str]) -> None:
    bad = f"{tmp_path}/no/such/dir/cx.json"
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower x2",
                 "--counterexample", bad]) == 2
    err = capsys.readouterr().err
    assert "error[V0006]: cannot write" in err and "Traceback" not in err
