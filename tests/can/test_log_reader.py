"""``picc can decode`` on logs that are not what a bus writes (issue 16): each
unreadable line is reported at its own line:col with a message in the user's
terms, frame lengths are those a bus can carry, a folder is a folder."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
from can_harness import platoon

from picc.can.codegen import load_interface
from picc.can.logs import LogError, read_candump, write_log
from picc.cli.main import main
from picc.runtime.values import Vid

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def dbc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dbc")
    assert main(["compile", str(ROOT / "examples/platoon/platoon.pi"), "-o", str(out)]) == 0
    return out / "platoon" / "platoon.dbc"


GOOD = "(0.100000) v2v0 18F00001#0102030405060708 R\n"


@pytest.mark.parametrize("line, col, why", [
    ("hello", 1, "not a candump line"),
    ("(abc) v2v0 18F00001#01", 2, "`abc` is not a time in seconds"),
    ("(nan) v2v0 18F00001#01", 2, "is not a time"),
    ("(-1) v2v0 18F00001#01", 2, "is not a time"),
    ("(0.1) v2v0 18F00001", 12, "a frame is ID#DATA"),
    ("(0.1) v2v0 18F0001#01", 12, "is not a CAN ID"),
    ("(0.1) v2v0 GGG#01", 12, "is not a CAN ID"),
    ("(0.1) v2v0 800#01", 12, "11-bit ID 800 is above 7FF"),
    ("(0.1) v2v0 C8F00001#01", 12, "sets bits above bit 29"),
    ("(0.1) v2v0 18F00001#0G", 22, "`G` in the data"),
    ("(0.1) v2v0 18F00001#012", 21, "odd number of hex digits"),
    ("(0.1) v2v0 18F00001#" + "00" * 9, 21, "9 data bytes: a classic frame carries at most 8"),
    ("(0.1) v2v0 18F00001##1" + "00" * 13, 23, "13 data bytes: a CAN FD frame carries"),
    ("(0.1) v2v0 18F00001##1" + "00" * 65, 23, "65 data bytes"),
    ("(0.1) v2v0 18F00001##X00", 22, "one hex digit of flags"),
    ("(0.1) v2v0 123#R9", 17, "a remote frame is ID#R"),
    ("(0.1) v2v0 18F00001#01 Q", 24, "only R (received) or T"),
])
def test_a_bad_line_is_reported_where_it_is(line: str, col: int, why: str) -> None:
    for end in ("\n", "\r\n", "\r"):
        text = GOOD + line + end + GOOD
        with pytest.raises(LogError) as e:
            read_candump(text)
        assert (e.value.line, e.value.column) == (2, col), (line, e.value)
        assert why in e.value.message


def test_every_frame_kind_a_bus_carries_reads_back(tmp_path: Path) -> None:
    frames = [
        can.Message(timestamp=0.5, arbitration_id=0x18F00001, data=bytes(8)),
        can.Message(timestamp=0.6, arbitration_id=0x123, is_extended_id=False, data=b"\x01"),
        can.Message(timestamp=0.7, arbitration_id=0x08210102, data=bytes(range(12)), is_fd=True,
                    bitrate_switch=True),
        can.Message(timestamp=0.8, arbitration_id=0x08210102, data=bytes(64), is_fd=True),
        can.Message(timestamp=0.9, arbitration_id=0x7FF, is_extended_id=False,
                    is_remote_frame=True),
        can.Message(timestamp=1.0, arbitration_id=0, is_error_frame=True, data=bytes(8)),
    ]
    write_log(tmp_path / "all.log", frames)
    got = read_candump((tmp_path / "all.log").read_text())
    def key(m: can.Message) -> tuple[object, ...]:
        # an error frame's ID is its error class (python-can writes one of its own)
        return (None if m.is_error_frame else m.arbitration_id, m.is_extended_id,
                bytes(m.data), m.is_fd, m.is_remote_frame, m.is_error_frame)
    assert [key(m) for m in got] == [key(m) for m in frames]
    assert got[2].bitrate_switch and not got[3].bitrate_switch


def _decode(capsys: pytest.CaptureFixture[str], log: Path, dbc: Path) -> tuple[int, str, str]:
    code = main(["can", "decode", str(log), "--dbc", str(dbc)])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err + cap.out
    return code, cap.out, cap.err


def test_decode_reports_the_line_and_column(tmp_path: Path, dbc: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "bad.log"
    log.write_text(GOOD * 3 + "(0.2) v2v0 18F00001#01Z\n")
    code, _, err = _decode(capsys, log, dbc)
    assert code == 1
    assert f"{log}:4:23: error[E0512]: `Z` in the data: data bytes are hex digits" in err


def test_decode_checks_lengths_against_the_dbc(tmp_path: Path, dbc: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    codec = load_interface(platoon(), "platoon")
    can_id, data = codec.encode_bcast(3, 0, (Vid(4),))
    frames = [can.Message(timestamp=0.1, arbitration_id=can_id, data=data),
              can.Message(timestamp=0.2, arbitration_id=can_id, data=data + bytes(7), is_fd=True),
              can.Message(timestamp=0.3, arbitration_id=can_id, data=data[:-1])]
    log = tmp_path / "len.log"
    write_log(log, frames)
    code, out, err = _decode(capsys, log, dbc)
    lines = out.splitlines()
    assert code == 0 and len(lines) == 3
    assert "PI_BCAST_1 SA=3" in lines[0]
    assert f"({len(data) + 7} data bytes, but PI_BCAST_1 has {len(data)})" in lines[1]
    assert f"({len(data) - 1} data bytes, but PI_BCAST_1 has {len(data)})" in lines[2]
    assert "3 frames, 2 not decoded" in err


def test_decode_a_folder_says_folder(tmp_path: Path, dbc: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run.log"
    folder.mkdir()
    code, _, err = _decode(capsys, folder, dbc)
    assert code == 1 and "error[F0002]: is a directory, not a CAN log" in err
    code, _, err = _decode(capsys, tmp_path / "missing.log", dbc)
    assert code == 2 and "error[F0001]: no such file" in err
    code, _, err = _decode(capsys, tmp_path / ("l" * 300 + ".log"), dbc)
    assert code == 2 and "error[F0008]" in err
    log = tmp_path / "ok.log"
    log.write_text(GOOD)
    code, _, err = _decode(capsys, log, tmp_path)
    assert code == 1 and "error[F0002]: is a directory, not a DBC file" in err


def test_a_binary_log_is_not_a_traceback(tmp_path: Path, dbc: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "bin.log"
    log.write_bytes(GOOD.encode() + b"\xff\xfe\x00garbage\n")
    code, _, err = _decode(capsys, log, dbc)
    assert code == 1 and f"{log}:2:1: error[E0512]: not a text log (byte 0xff)" in err
