"""``picc verify --schedule periodic --counterexample FILE`` and ``picc replay
SPEC FILE``: the generated controllers make the counterexample's events; bad
input is a clear error, never a traceback."""

from __future__ import annotations

import json
import tomllib
from functools import cache
from pathlib import Path

import pytest

from picc.cli.main import main

from .helpers import LOCKED, PLATOON, spec

FLAW = "Leader, Follower x2, Joiner@3 x2"
SAFETY = ("no_deadlock", "exclusive_cooperation", "no_orphan_message")
ROOT = Path(__file__).resolve().parents[2]


@cache
def _flaw_file(tmp: str) -> str:
    out = f"{tmp}/flaw.json"
    args = ["verify", PLATOON, "--instance", FLAW, "--schedule", "periodic",
            "--counterexample", out]
    for p in SAFETY:
        args += ["--property", p]
    assert main(args) == 1
    return out


@pytest.fixture(scope="module")
def flaw(tmp_path_factory: pytest.TempPathFactory) -> str:
    return _flaw_file(str(tmp_path_factory.mktemp("flaw")))


def test_every_counterexample_of_the_flaw_replays_exit_0(
        flaw: str, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(Path(flaw).read_text(encoding="utf-8"))
    assert data["schedule"] == "periodic"
    assert sorted(c["name"] for c in data["counterexamples"]) == sorted(SAFETY)
    capsys.readouterr()
    assert main(["replay", PLATOON, flaw, "--events"]) == 0
    out = capsys.readouterr().out
    for p in SAFETY:
        line = next(x for x in out.splitlines() if x.startswith(p + ":"))
        assert "the same events as the counterexample" in line
    # the follower (vehicle 3) answers both joiners' broadcasts
    assert "V3   brecv b<c4.1> from V4" in out and "V3   brecv b<c5.1> from V5" in out
    assert main(["replay", PLATOON, flaw, "--json", "--property", "no_deadlock"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["same"] is True and [c["name"] for c in doc["counterexamples"]] == ["no_deadlock"]
    c = doc["counterexamples"][0]
    assert c["events"] == c["expected_events"] > 50 and c["divergence"] is None


def test_a_tampered_counterexample_replays_exit_1_with_the_divergence(
        flaw: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(Path(flaw).read_text(encoding="utf-8"))
    steps = data["counterexamples"][0]["steps"]
    # the first get_id query's answer changed to another vehicle
    for n, period in enumerate(steps, 1):
        q = next((s for s in period[4] if s[0] == "query" and s[4] == "get_id"), None)
        if q is not None:
            q[5] = [{"vid": 1}]
            break
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data), encoding="utf-8")
    capsys.readouterr()
    assert main(["replay", PLATOON, str(bad), "--property",
                 data["counterexamples"][0]["name"]]) == 1
    out = capsys.readouterr().out
    assert f"DIVERGES: period {n}, vehicle" in out and "query get_id<V1>" in out


def test_the_interleaving_counterexample_of_the_flaw_does_not_replay(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / "cx.json")
    assert main(["verify", PLATOON, "--instance", FLAW, "--property", "no_deadlock",
                 "--counterexample", out]) == 1
    assert json.loads(Path(out).read_text(encoding="utf-8"))["schedule"] == "interleaving"
    capsys.readouterr()
    assert main(["replay", PLATOON, out]) == 1
    assert "no_deadlock: " in (o := capsys.readouterr().out) and "DIVERGES" in o


def _replay_err(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    assert main(["replay", *argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_bad_counterexample_files_are_clear_errors(
        flaw: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads(Path(flaw).read_text(encoding="utf-8"))

    def write(name: str, body: object) -> str:
        p = tmp_path / name
        p.write_text(body if isinstance(body, str) else json.dumps(body), encoding="utf-8")
        return str(p)

    cases = {
        str(tmp_path / "missing.json"): "no such file",
        str(tmp_path): "is a directory",
        write("trunc.json", Path(flaw).read_text(encoding="utf-8")[:200]): "not JSON",
        write("list.json", [1, 2]): "not a counterexample file",
        write("old.json", {k: v for k, v in data.items() if k != "spec_sha256"}):
            "`spec_sha256` is missing",
        write("veh.json", data | {"vehicles": [{"addr": 7, "role": "Leader"}]}):
            "vehicle 1 of `vehicles`",
        write("sched.json", data | {"schedule": "lockstep"}): "unknown schedule",
    }
    steps = json.loads(json.dumps(data))
    steps["counterexamples"][0]["steps"][3][4][0][2] = "Pilot"
    cases[write("state.json", steps)] = "is not a state of this spec's behaviors"
    chan = json.loads(json.dumps(data))
    chan["counterexamples"][0]["steps"][0][4][0][4] = {"bogus": 1}
    cases[write("value.json", chan)] = "unknown value"
    fields = json.loads(json.dumps(data))
    fields["counterexamples"][0]["steps"][0][4][0][5] = 7     # a command's values: a number
    cases[write("fields.json", fields)] = "a step's fields are not those picc verify writes"
    for path, needle in cases.items():
        err = _replay_err([PLATOON, path], capsys)
        assert "error[V0014]" in err and needle in err, (path, err)
    # a counterexample of another spec
    err = _replay_err([LOCKED, flaw], capsys)
    assert "a counterexample of another spec" in err
    err = _replay_err([PLATOON, flaw, "--property", "nonsense"], capsys)
    assert "no counterexample of nonsense" in err
    err = _replay_err([str(tmp_path / "nope.pi"), flaw], capsys)
    assert "F0001" in err


def test_verify_json_names_the_schedule(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower x2",
                 "--schedule", "periodic", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["schedule"] == "periodic" and data["reductions"]["por"] is False
    fails = [p for p in data["properties"] if p["verdict"] == "fails"]
    assert fails and all(p["counterexample"] for p in fails)


def test_periodic_with_faults_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", spec("handshake"), "--instance", "Leader, Follower",
                 "--schedule", "periodic", "--faults", "loss"]) == 2
    err = capsys.readouterr().err
    assert "error[V0013]" in err and "Traceback" not in err


def _vehicles(path: Path | str) -> list[tuple[str, str, int, float]]:
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    return [(v["name"], v["role"], v["lane"], v["s_m"]) for v in doc["vehicles"]]


def test_replay_writes_the_shipped_flaw_scenario(
        flaw: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sc" / "flaw.toml"
    out.parent.mkdir()
    assert main(["replay", PLATOON, flaw, "--scenario", str(out)]) == 0
    # the counterexample's vehicles, both joiners ahead of the follower they
    # pick, as in examples/platoon/flaw.toml
    assert _vehicles(out) == _vehicles(ROOT / "examples/platoon/flaw.toml")
    with open(out, "rb") as f:
        doc = tomllib.load(f)
    assert (out.parent / doc["scenario"]["spec"]).resolve() == Path(PLATOON).resolve()


@pytest.mark.parametrize("inst,needle", [
    ("Leader, Follower, Joiner@2 x3", "3 joiners pick F1"),
    ("Leader, Leader, Follower, Joiner@3", "one vehicle without a leader"),
    ("Leader, Follower, Joiner@1", "is not a follower"),
])
def test_no_scenario_where_the_layout_does_not_fit(inst: str, needle: str) -> None:
    from picc.verify.instance import parse_instance
    from picc.verify.toscenario import ScenarioError, scenario_text
    with pytest.raises(ScenarioError, match=needle):
        scenario_text(parse_instance(inst), [], PLATOON, "out.toml")
