"""The DBCs picc writes, read by standard tools: ``cantools decode`` (the
command) decodes a run's whole log with the run's DBC, no mask; the spec's DBC
carries the J1939 attributes and lists each parameter group as J1939 tools
look it up."""

from __future__ import annotations

import hmac
import json
import re
import subprocess
import sys
from pathlib import Path

import cantools
import pytest

from picc.can import ids
from picc.can.catalogue import build_catalogue
from picc.can.dbc import build_run_database, vehicle_node_names
from picc.can.secoc import TICKS_PER_S
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.prepare import prepare
from tests.can.can_harness import platoon
from tests.cli.conftest import ROOT, picc


def _cantools_decode(dbc: Path, log: Path) -> list[str]:
    """``cantools decode --single-line DBC < LOG``, one output line per frame."""
    with log.open("rb") as stdin:
        run = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                              str(dbc)], stdin=stdin, capture_output=True, timeout=120,
                             check=False)
    assert run.returncode == 0, run.stderr.decode()
    return run.stdout.decode().splitlines()


def test_cantools_decodes_every_frame_of_the_run_with_its_dbc(homogeneous_run: Path) -> None:
    log = homogeneous_run / "can.log"
    frames = log.read_text().splitlines()
    assert len(frames) > 100                       # two joins' worth of π traffic
    lines = _cantools_decode(homogeneous_run / "can.dbc", log)
    assert len(lines) == len(frames)
    assert not [ln for ln in lines if "Unknown frame id" in ln or " :: " not in ln]
    # each frame's message is named after its sender and destination as the scenario names them
    names = {v["address"]: v["name"] for v in
             json.loads((homogeneous_run / "summary.json").read_text())["per_vehicle"]}
    kinds = set()
    for frame, line in zip(frames, lines):
        can_id = int(re.search(r" (\w+)#", frame).group(1), 16)
        message = line.split(" :: ")[1].split("(")[0]
        kind, sa, ps = message.split("_")[:-1], can_id & 0xFF, (can_id >> 8) & 0xFF
        kinds.add("_".join(kind[:2]))
        if ps in names:                            # addressed to a vehicle
            assert message.endswith(f"_{names[sa]}_{names[ps]}"), (frame, line)
        else:
            assert message.endswith(f"_{names[sa]}"), (frame, line)
    assert {"PI_BCAST", "PI_OFFER", "PI_TAKEN", "PI_ACK"} <= kinds


@pytest.fixture(scope="module")
def secured_run(picc_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The homogeneous experiment with authenticated frames, 10 s simulated."""
    out = tmp_path_factory.mktemp("secured")
    text = (ROOT / "examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
    text = text.replace('spec = "platoon.pi"',
                        f'spec = "{ROOT / "examples/platoon/platoon.pi"}"')
    scenario = out / "secured.toml"
    scenario.write_text(text + '\n[can]\nsecurity = "hmac-sha256"\n', encoding="utf-8")
    run = picc(["simulate", str(scenario), "--out", str(out / "run"), "--duration", "10",
                "--no-progress"], picc_env)
    assert run.returncode == 0, run.stderr
    return out


def test_cantools_decodes_an_authenticated_run_with_its_dbc(secured_run: Path) -> None:
    """Every secured frame of the log decodes with the run's DBC: the π fields,
    and the freshness and MAC where the CAN layer put them -- the MAC is the
    scenario's key's HMAC over the frame's ID, PDU and the freshness the
    freshness signal's low bytes stand for."""
    log = secured_run / "run" / "can.log"
    frames = log.read_text().splitlines()
    lines = _cantools_decode(secured_run / "run" / "can.dbc", log)
    assert len(frames) > 100 and len(lines) == len(frames)
    got = prepare(str(secured_run / "secured.toml"), Diagnostics(), SourceMap())
    assert got is not None
    sec = got[0].security.for_group(0)
    db = cantools.database.load_file(str(secured_run / "run" / "can.dbc"))
    kinds = set()
    for frame, line in zip(frames, lines):
        assert " :: " in line and "Unknown" not in line and "Wrong" not in line, line
        t = float(frame[1:frame.index(")")])
        can_id, _, hexdata = re.search(r" (\w+)#(#\w)?(\w*)", frame).groups()
        data = bytes.fromhex(hexdata)
        signals = dict(re.findall(r"(\w+): ([^,)]+)", line.split(" :: ")[1]))
        fv, mac = int(signals["SECOC_FV"]), int(signals["SECOC_MAC"])
        kinds.add(line.split(" :: ")[1].split("_")[1])
        # the sender's clock when it queued the frame: up to 10 ms before it went out
        clock = int(t * TICKS_PER_S)
        fresh = next(f for f in range(clock - TICKS_PER_S // 100, clock + 2)
                     if f & 0xFFFF == fv)
        message = db.get_message_by_frame_id(int(can_id, 16))
        pdu_len = message.get_signal_by_name("SECOC_FV").start // 8
        assert data[pdu_len:pdu_len + 6] == fv.to_bytes(2, "little") + mac.to_bytes(4, "little")
        assert not any(data[pdu_len + 6:])                     # the padding
        pdu = data[:pdu_len]
        expect = hmac.digest(sec.key, int(can_id, 16).to_bytes(4, "big") + pdu
                             + fresh.to_bytes(8, "big"), "sha256")[:4]
        assert mac.to_bytes(4, "little") == expect, line
    assert {"BCAST", "OFFER", "TAKEN", "ACK"} <= kinds


def test_the_spec_dbc_alone_needs_a_mask_with_cantools(homogeneous_run: Path) -> None:
    """What the run's DBC is for: cantools matches whole IDs."""
    lines = _cantools_decode(homogeneous_run / "platoon" / "platoon.dbc",
                             homogeneous_run / "can.log")
    assert all("Unknown frame id" in ln for ln in lines)


def test_the_spec_dbc_is_laid_out_as_j1939_databases_are(homogeneous_run: Path) -> None:
    path = homogeneous_run / "platoon" / "platoon.dbc"
    text = path.read_text()
    assert 'BA_ "ProtocolType" "J1939";' in text
    assert 'BA_ "BusType" "CAN";' in text
    db = cantools.database.load_file(str(path))
    assert db.dbc.attributes["ProtocolType"].value == "J1939"
    for m in db.messages:
        assert m.protocol == ("j1939" if m.length <= 8 else None), m.name
        assert m.is_extended_frame, m.name
        unpacked = cantools.j1939.frame_id_unpack(m.frame_id)
        if m.comment.startswith("[v2v]"):
            assert unpacked.source_address == ids.NULL_ADDRESS, m.name
        else:                                      # the car or the controller on its own bus
            assert unpacked.source_address in (ids.PLANT_SA, ids.CONTROLLER_SA), m.name
    station = {n.name: n.dbc.attributes.get("NmStationAddress") for n in db.nodes}
    assert station["VEHICLE_PLATFORM"].value == ids.PLANT_SA


def test_a_j1939_tool_finds_each_frame_by_its_pgn(homogeneous_run: Path) -> None:
    """J1939 tools look a frame up by its PGN (PDU1: PS is the destination, not part of
    it), ignoring priority and source: every logged frame finds exactly one message."""
    db = cantools.database.load_file(str(homogeneous_run / "platoon" / "platoon.dbc"))

    def pgn(frame_id: int) -> int:
        u = cantools.j1939.frame_id_unpack(frame_id & 0x1FFFFFFF)
        ps = u.pdu_specific if u.pdu_format >= 240 else 0
        return cantools.j1939.pgn_pack(u.reserved, u.data_page, u.pdu_format, ps)

    by_pgn: dict[int, list[str]] = {}
    for m in db.messages:
        by_pgn.setdefault(pgn(m.frame_id), []).append(m.name)
    for frame in (homogeneous_run / "can.log").read_text().splitlines():
        can_id = int(re.search(r" (\w+)#", frame).group(1), 16)
        assert len(by_pgn.get(pgn(can_id), [])) == 1, frame


@pytest.mark.parametrize("vehicles, expected", [
    ([("L", 1), ("F1", 2)], {1: "L", 2: "F1"}),
    ([("car-1", 1), ("2nd", 2)], {1: "car_1", 2: "_2nd"}),            # made identifiers
    ([("a", 1), ("a", 2)], {1: "V1", 2: "V2"}),                       # same name, two groups
    ([("x", 3), ("y", 3)], {3: "V3"}),                                # one address, two groups
    ([("VEHICLE_PLATFORM", 4)], {4: "V4"}),                           # a platform node's name
])
def test_node_names_of_a_run(vehicles: list[tuple[str, int]], expected: dict[int, str]) -> None:
    assert vehicle_node_names(vehicles) == expected


def test_a_run_dbc_lists_each_id_once() -> None:
    catalogue = build_catalogue(platoon(), Diagnostics())
    assert catalogue is not None
    db = build_run_database(catalogue, [(f"v{a}", a) for a in range(1, 6)])
    frame_ids = [m.frame_id for m in db.messages]
    assert len(frame_ids) == len(set(frame_ids))
    offers = [m for m in db.messages if m.name.startswith("PI_OFFER_1_")]
    assert len(offers) == 5 * 4                    # every sender to every other vehicle
    assert all(m.senders == [m.name.split("_")[3]] for m in offers)


@pytest.mark.parametrize("which", ["plain", "secured"])
def test_picc_can_msc_charts_a_run_with_its_own_dbc(which: str, homogeneous_run: Path,
                                                    secured_run: Path,
                                                    picc_env: dict[str, str]) -> None:
    """The run's DBC names messages after sender and destination; the chart reads
    their type from the name (and skips the trailer of a secured run)."""
    folder = homogeneous_run if which == "plain" else secured_run / "run"
    run = picc(["can", "msc", str(folder / "can.log"), "--dbc", str(folder / "can.dbc")],
               picc_env)
    assert run.returncode == 0, run.stderr
    rows = run.stdout.splitlines()[1:]
    assert any(r.rstrip().endswith("'b<J1.c1>") for r in rows), run.stdout[:2000]
    assert any(" offer " in r or "#0" in r for r in rows)


def test_picc_can_msc_without_the_run_dbc_says_what_a_secured_log_needs(
        secured_run: Path, picc_env: dict[str, str]) -> None:
    run = picc(["can", "msc", str(secured_run / "run" / "can.log")], picc_env)
    assert run.returncode == 0, run.stderr
    assert "--dbc can.dbc" in run.stderr
