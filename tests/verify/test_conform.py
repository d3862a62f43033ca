"""``picc conform``: the CAN logs of both shipped experiments (made here by
``picc simulate``) are paths of the model; logs tampered with — a value
changed, a message dropped, duplicated, or reordered where the order matters
— are not, and the first divergence is named in spec terms; bad inputs are
clear errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from picc.can.logs import read_frames
from picc.cli.conform import instances_of
from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.scenario import load_scenario
from picc.verify.conformance import BusMessage, bus_messages_by_bus, check_buses
from picc.verify.model import Model

from .helpers import PLATOON, ROOT, table

EXPERIMENTS = ("homogeneous", "heterogeneous")


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each experiment run for 20 s (every join is done by then) with its CAN log."""
    out = {}
    for name in EXPERIMENTS:
        d = tmp_path_factory.mktemp(name) / "run"
        assert main(["simulate", f"{ROOT}/examples/platoon/{name}.toml", "--duration", "20",
                     "--out", str(d), "--no-progress", "--json"]) == 0
        out[name] = d / "can.log"
    return out


def _conform(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["conform", *args])
    out, err = capsys.readouterr()
    return code, out, err


def _scenario(name: str) -> str:
    return f"{ROOT}/examples/platoon/{name}.toml"


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_the_experiments_logs_conform(logs: dict[str, Path], name: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    code, out, _ = _conform(capsys, str(logs[name]), "--scenario", _scenario(name), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["conforms"] is True and doc["complete"]
    assert doc["vehicles"] == 9 and doc["buses"] == 1
    assert doc["checked"] == doc["messages"] >= 60       # joins: requests, answers, merges
    code, out, _ = _conform(capsys, str(logs[name]), "--scenario", _scenario(name),
                            "--spec", PLATOON)
    assert code == 0 and "conforms" in out


def _messages(log: Path) -> list[BusMessage]:
    return bus_messages_by_bus(read_frames(log))["v2v0"]


def _check(msgs: list[BusMessage], name: str = "homogeneous") -> object:
    diags, sources = Diagnostics(), SourceMap()
    sc = load_scenario(_scenario(name), diags, sources)
    msgs = [dataclasses.replace(m, index=i + 1) for i, m in enumerate(msgs)]
    return check_buses(Model(table(PLATOON)), instances_of(sc), {"v2v0": msgs})


def _first(msgs: list[BusMessage], pred) -> int:                  # type: ignore[no-untyped-def]
    return next(i for i, m in enumerate(msgs) if pred(m))


def test_a_changed_value_diverges_there(logs: dict[str, Path]) -> None:
    msgs = _messages(logs["homogeneous"])
    # a follower names itself to a joiner; claim another vehicle instead
    k = _first(msgs, lambda m: m.kind == "send" and m.text.endswith(f"<V{m.src}>"))
    bad = list(msgs)
    bad[k] = dataclasses.replace(bad[k], text=bad[k].text.replace(f"V{msgs[k].src}>", "V1>"))
    r = _check(bad)
    assert r.conforms is False and r.checked == k
    d = r.divergence
    assert d.vehicle == msgs[k].src and d.role == "Follower"
    assert any(f"<V{msgs[k].src}>" in e for e in d.expected)    # what it would have sent


def test_a_changed_broadcast_value_diverges(logs: dict[str, Path]) -> None:
    msgs = _messages(logs["heterogeneous"])
    k = _first(msgs, lambda m: m.kind == "bcast")
    bad = list(msgs)
    bad[k] = dataclasses.replace(bad[k], text="<V1>")
    r = _check(bad, "heterogeneous")
    assert r.conforms is False and r.divergence.message.index == k + 1


@pytest.mark.parametrize("kind", ["send", "bcast"])
def test_a_dropped_message_diverges(logs: dict[str, Path], kind: str) -> None:
    msgs = _messages(logs["homogeneous"])
    k = _first(msgs, lambda m: m.kind == kind)
    r = _check(msgs[:k] + msgs[k + 1:])
    assert r.conforms is False and r.checked >= k


@pytest.mark.parametrize("kind", ["send", "bcast"])
def test_a_duplicated_message_diverges(logs: dict[str, Path], kind: str) -> None:
    msgs = _messages(logs["homogeneous"])
    k = _first(msgs, lambda m: m.kind == kind)
    r = _check(msgs[:k + 1] + [msgs[k]] + msgs[k + 1:])
    assert r.conforms is False and r.checked == k + 1


def test_reordering_matters_only_where_the_model_orders(logs: dict[str, Path]) -> None:
    msgs = _messages(logs["homogeneous"])
    # two messages of different vehicle pairs, next to each other: they commute
    k = next(i for i in range(len(msgs) - 1)
             if msgs[i].kind == msgs[i + 1].kind == "send"
             and {msgs[i].src, msgs[i].dst}.isdisjoint({msgs[i + 1].src, msgs[i + 1].dst}))
    swapped = list(msgs)
    swapped[k], swapped[k + 1] = swapped[k + 1], swapped[k]
    assert _check(swapped).conforms is True
    # an answer moved before the request it answers: the model cannot
    req = _first(msgs, lambda m: m.kind == "send" and m.src == 2 and m.dst >= 6)
    ans = _first(msgs, lambda m: m.kind == "send" and m.src == msgs[req].dst and m.dst == 2)
    assert req < ans
    bad = list(msgs)
    bad.insert(req, bad.pop(ans))
    r = _check(bad)
    assert r.conforms is False and r.divergence.message.index == req + 1


def test_a_divergence_reads_in_spec_terms(logs: dict[str, Path], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A log tampered with on the bus: every frame of one joiner's broadcast
    (its join request) removed.  The followers' answers to it then diverge."""
    lines = logs["homogeneous"].read_text().splitlines()
    frames = read_frames(logs["homogeneous"])
    first = next(f for f in frames if (f.arbitration_id >> 8 & 0xFF) == 0xFF)  # a broadcast
    ident = f"{first.arbitration_id:08X}#"
    kept = [ln for ln in lines if ident not in ln]
    assert len(kept) < len(lines)
    bad = tmp_path / "dropped.log"
    bad.write_text("\n".join(kept) + "\n")
    capsys.readouterr()
    code, out, _ = _conform(capsys, str(bad), "--scenario", _scenario("homogeneous"))
    assert code == 1
    assert "DIVERGES at message" in out and "(line " in out
    assert f"vehicle {first.arbitration_id & 0xFF}" in out
    code, out, _ = _conform(capsys, str(bad), "--scenario", _scenario("homogeneous"), "--json")
    doc = json.loads(out)
    assert code == 1 and doc["conforms"] is False
    joiner = first.arbitration_id & 0xFF
    # the first follower answers a request it never heard
    d = doc["divergence"]
    assert d["dst"] == joiner and d["vehicle"] == d["src"] and d["role"] == "Follower"
    assert doc["divergence"]["waiting"] and doc["divergence"]["reason"]


def test_a_fleet_log_is_checked_bus_by_bus(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Two platoons on two CAN groups: each bus against its own vehicles."""
    spec = f"{ROOT}/examples/platoon/platoon.pi"
    sc = tmp_path / "fleet.toml"
    sc.write_text(f'[scenario]\nname = "fleet"\nspec = "{spec}"\nduration_s = 15.0\nseed = 1\n'
                  '[road]\nlanes = 2\n[radio]\nrange_m = 300.0\n'
                  '[defaults]\ncar = "prius"\n'
                  + "".join(f'[[platoons]]\nname = "p{g}"\ns_m = {200 + 1000 * g}\n'
                            f'speed_m_s = 25.0\nsize = 3\nspacing_m = 10.0\njoiners = 2\n'
                            f'group = {g}\n' for g in range(2)))
    assert main(["simulate", str(sc), "--out", str(tmp_path / "run"), "--no-progress",
                 "--json"]) == 0
    capsys.readouterr()
    code, out, _ = _conform(capsys, str(tmp_path / "run" / "can.log"), "--scenario", str(sc),
                            "--json")
    doc = json.loads(out)
    assert code == 0 and doc["conforms"] and doc["buses"] == 2 and doc["vehicles"] == 10


def test_bad_inputs_are_clear_errors(logs: dict[str, Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    sc = _scenario("homogeneous")
    cases = [
        ([str(tmp_path / "missing.log"), "--scenario", sc], "missing.log"),
        ([str(logs["homogeneous"]), "--scenario", str(tmp_path / "none.toml")], "none.toml"),
        ([str(logs["homogeneous"]), "--scenario", sc, "--limit", "0"], "V0004"),
    ]
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    cases.append(([str(text), "--scenario", sc], "V0011"))
    broken = tmp_path / "broken.log"
    broken.write_text("(0.0) v2v0 0C41FF06#31A0410000\nthis is not a frame\n")
    cases.append(([str(broken), "--scenario", sc], "broken.log:2:"))
    # a log of nine vehicles against a scenario of five
    cases.append(([str(logs["homogeneous"]), "--scenario", _scenario("braking")], "V0012"))
    for args, want in cases:
        capsys.readouterr()
        code, out, err = _conform(capsys, *args)
        assert code == 2, (args, out, err)
        assert want in err and "Traceback" not in err, (args, err)
