"""picc's one convention for machine output (``picc/cli/jsonout.py``): every
command that reports a result takes ``--json``; stdout then holds exactly one
JSON document and nothing else, and the exit code is the plain command's.
Each command is run as a real subprocess, on good input and on bad."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from picc.cli.main import build_parser

from .conftest import ROOT, picc

SPEC = str(ROOT / "examples/platoon/platoon.pi")
REPORTING = ("check", "graph", "compile", "can decode", "can msc", "simulate", "verify",
             "sweep", "falsify", "run", "hub", "conform", "replay")


def _parser(path: str):
    p = build_parser()
    for word in path.split():
        sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
        p = sub.choices[word]
    return p


@pytest.mark.parametrize("command", REPORTING)
def test_every_reporting_command_takes_json_with_help(command: str) -> None:
    [opt] = [a for a in _parser(command)._actions if "--json" in a.option_strings]
    assert opt.help and "JSON" in opt.help


def _doc(run) -> object:
    """stdout must be one JSON document with nothing before or after it."""
    return json.loads(run.stdout)


def _broken(tmp: Path) -> Path:
    bad = tmp / "bad.pi"
    bad.write_text("behavior A {\n    A = 'x . A\n}\n", encoding="utf-8")   # x: not in the interface
    return bad


def test_check_json_is_format_json(picc_env, tmp_path: Path) -> None:
    bad = _broken(tmp_path)
    a = picc(["check", "--json", str(bad)], picc_env)
    b = picc(["check", "--format", "json", str(bad)], picc_env)
    assert a.returncode == b.returncode == 1 and a.stdout == b.stdout
    [d] = _doc(a)
    assert d["code"] == "E0104" and d["line"] == 2
    ok = picc(["check", "--json", SPEC], picc_env)
    assert ok.returncode == 0 and _doc(ok) == [] and ok.stderr == ""


def test_graph_json_lists_the_files_and_the_folder(picc_env, tmp_path: Path) -> None:
    run = picc(["graph", SPEC, "-o", str(tmp_path / "g"), "--json"], picc_env)
    assert run.returncode == 0, run.stderr
    doc = _doc(run)
    assert doc["ok"] is True and doc["diagnostics"] == [] and doc["folder"] == str(tmp_path / "g")
    names = sorted(Path(f).name for f in doc["files"])
    assert names == sorted(p.name for p in (tmp_path / "g").iterdir())
    assert "JoinerHA.automaton.dot" in names and "Follower.behavior.dot" in names
    assert run.stderr == ""


def test_graph_without_json_says_where_it_wrote(picc_env, tmp_path: Path) -> None:
    run = picc(["graph", SPEC], picc_env, cwd=tmp_path)
    assert run.returncode == 0
    assert (tmp_path / "platoon-graphs").is_dir()
    assert "wrote 6 DOT files into platoon-graphs/ (the default folder" in run.stderr
    assert run.stdout.splitlines()[0].startswith("platoon-graphs/")
    chosen = picc(["graph", SPEC, "-o", str(tmp_path / "mine")], picc_env)
    assert f"into {tmp_path / 'mine'}/" in chosen.stderr and "default folder" not in chosen.stderr


@pytest.mark.parametrize("command", ["graph", "compile"])
def test_a_spec_with_errors_still_gives_one_document(command: str, picc_env,
                                                     tmp_path: Path) -> None:
    run = picc([command, str(_broken(tmp_path)), "-o", str(tmp_path / "o"), "--json"], picc_env)
    assert run.returncode == 1
    doc = _doc(run)
    assert doc["ok"] is False and [d["code"] for d in doc["diagnostics"]] == ["E0104"]
    assert doc["files"] == []
    assert "error[E0104]" not in run.stderr          # the diagnostics are in the document


def test_compile_json_names_the_package_and_its_files(picc_env, tmp_path: Path) -> None:
    run = picc(["compile", SPEC, "-o", str(tmp_path), "--json"], picc_env)
    assert run.returncode == 0, run.stderr
    doc = _doc(run)
    assert doc["package"] == str(tmp_path / "platoon")
    assert {Path(f).name for f in doc["files"]} >= {"controller.py", "platoon.dbc"}
    assert all(Path(f).is_file() for f in doc["files"]) and run.stderr == ""


def test_can_decode_json_has_every_frame(picc_env, homogeneous_run: Path) -> None:
    log = homogeneous_run / "can.log"
    run = picc(["can", "decode", str(log), "--dbc", str(homogeneous_run / "can.dbc"), "--json"],
                picc_env)
    assert run.returncode == 0, run.stderr
    doc = _doc(run)
    lines = [x for x in log.read_text().splitlines() if x.strip()]
    assert doc["count"] == len(doc["frames"]) == len(lines) and doc["not_decoded"] == 0
    first = doc["frames"][0]
    assert first["message"].startswith("PI_") and isinstance(first["signals"], dict)
    assert run.stderr == ""
    # a frame the DBC does not know is a row with the reason, not a failure
    odd = homogeneous_run.parent / "odd.log"
    odd.write_text(lines[0] + "\n(1.0) v2v0 1FFFFFFF#00\n", encoding="utf-8")
    mixed = _doc(picc(["can", "decode", str(odd), "--dbc", str(homogeneous_run / "can.dbc"),
                       "--json"], picc_env))
    assert mixed["not_decoded"] == 1 and mixed["frames"][1]["error"] == "not in the DBC"


def test_can_msc_json_has_lifelines_and_events(picc_env, homogeneous_run: Path) -> None:
    run = picc(["can", "msc", str(homogeneous_run / "can.log"), "--json"], picc_env)
    assert run.returncode == 0, run.stderr
    doc = _doc(run)
    names = [x["name"] for x in doc["lifelines"]]
    assert names[:2] == ["L", "F1"] and "J4" in names          # the scenario's names
    kinds = {e["kind"] for e in doc["events"]}
    assert "bcast" in kinds and "offer" in kinds
    assert all(e["from"] in {x["address"] for x in doc["lifelines"]} for e in doc["events"])


def test_simulate_and_verify_json(picc_env, tmp_path: Path) -> None:
    sim = picc(["simulate", str(ROOT / "examples/platoon/homogeneous.toml"), "--duration", "2",
                "--json"], picc_env)
    assert sim.returncode == 0 and _doc(sim)["vehicles"] == 9
    ver = picc(["verify", SPEC, "--instance", "Leader, Follower, Joiner", "--json"], picc_env)
    assert ver.returncode == 0 and isinstance(_doc(ver), dict)


def test_input_with_errors_is_a_document_too(picc_env, tmp_path: Path) -> None:
    """simulate, verify, sweep and falsify: {"ok": false, "diagnostics": [...]} on
    stdout, the plain command's exit code, and no rendered diagnostics on stderr."""
    scen = tmp_path / "bad.toml"
    scen.write_text('[scenario]\nname = "x"\n', encoding="utf-8")
    camp = tmp_path / "bad_campaign.toml"
    camp.write_text('[campaign]\nname = "x"\n', encoding="utf-8")
    cases = {
        ("simulate", str(scen)): ("scenario", "S0002"),
        ("verify", str(_broken(tmp_path)), "--instance", "A"): ("spec", "E0104"),
        ("sweep", str(camp), "--workers", "0"): ("campaign", "C0002"),
        ("falsify", str(camp), "--workers", "0"): ("campaign", "C0002"),
    }
    for args, (key, code) in cases.items():
        run = picc([*args, "--json"], picc_env)
        plain = picc(list(args), picc_env)
        assert run.returncode == plain.returncode == 1, (args, run.stderr)
        doc = _doc(run)
        assert doc[key] == args[1] and doc["ok"] is False, doc
        assert code in [d["code"] for d in doc["diagnostics"]], doc
        assert f"error[{code}]" not in run.stderr and f"error[{code}]" in plain.stderr


def test_conform_follows_the_convention(picc_env, homogeneous_run: Path, tmp_path: Path) -> None:
    log = str(homogeneous_run / "can.log")
    scen = str(ROOT / "examples/platoon/homogeneous.toml")
    ok = picc(["conform", log, "--scenario", scen, "--json"], picc_env)
    assert ok.returncode == 0 and _doc(ok)["conforms"] is True, ok.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\n', encoding="utf-8")
    run = picc(["conform", log, "--scenario", str(bad), "--json"], picc_env)
    plain = picc(["conform", log, "--scenario", str(bad)], picc_env)
    assert run.returncode == plain.returncode == 2          # conform: an unreadable scenario
    doc = _doc(run)
    assert doc["ok"] is False and "S0002" in [d["code"] for d in doc["diagnostics"]]
    assert "error[S0002]" not in run.stderr and "error[S0002]" in plain.stderr
