"""Logs of a run (candump .log, Vector .asc/.blf), decoding with cantools, the
π-level chart, and ``picc can``."""

from __future__ import annotations

import os
import subprocess
import sys

import cantools
import pytest
from can_harness import Join, platoon

from picc.can import ids
from picc.can.codegen import load_interface, render
from picc.can.logs import RunLog, read_frames, read_pi_events
from picc.can.msc import MscEvent, events_from_messages, label_of, render_png, render_text
from picc.can.simbus import Faults, SimBus
from picc.cli.main import main
from picc.runtime.transport import Broadcast, Offer, Taken


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("logs")
    codec = load_interface(platoon(), "platoon")
    dbc = tmp / "platoon.dbc"
    dbc.write_text(render(platoon(), "platoon")["platoon.dbc"])
    bus = SimBus(500_000, seed=1, faults=Faults(loss=0.3))
    logs = [RunLog(tmp / f"run{s}") for s in (".log", ".asc", ".blf")]
    for log in logs:
        bus.add_listener(log)
    join = Join(lambda a: bus.endpoint(a, codec), bus.advance)
    join.run(2000)
    for log in logs:
        log.close()
    bus.close()
    assert join.done
    return tmp, dbc, join, bus.stats().frames


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_every_format_reads_back_with_simulated_time(run, suffix) -> None:
    tmp, _, _, n = run
    frames = read_frames(tmp / f"run{suffix}")
    ref = read_frames(tmp / "run.log")
    assert len(frames) == len(ref) == n
    for a, b in zip(frames, ref):
        assert (a.arbitration_id, bytes(a.data), a.is_extended_id) == \
            (b.arbitration_id, bytes(b.data), b.is_extended_id)
        assert a.timestamp == pytest.approx(b.timestamp, abs=1e-5)
    assert 0.0 < ref[0].timestamp < 1.0          # simulated, not wall-clock, time


def test_candump_log_decodes_with_cantools(run) -> None:
    tmp, dbc, _, _ = run
    db = cantools.database.load_file(str(dbc), frame_id_mask=ids.FRAME_ID_MASK)
    names = []
    for m in read_frames(tmp / "run.log"):
        msg = db.get_message_by_frame_id(m.arbitration_id & ids.FRAME_ID_MASK)
        msg.decode(bytes(m.data))
        names.append(msg.name)
    assert {"PI_BCAST_1", "PI_OFFER_1", "PI_OFFER_0", "PI_TAKEN", "PI_ACK"} <= set(names)


def test_cantools_decode_command_line(run) -> None:
    tmp, dbc, _, _ = run
    text = (tmp / "run.log").read_text()
    out = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                          "-m", hex(ids.FRAME_ID_MASK), str(dbc)],
                         input=text, capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert len(lines) == len(text.splitlines())
    assert all("Unknown frame id" not in ln for ln in lines)
    assert any("PI_OFFER_1(" in ln and "V1_TAG: CHAN" in ln for ln in lines)


def test_log_events_are_the_pi_messages_of_the_run(run) -> None:
    """The chart read from the log shows each π message once, in the order the
    endpoints were handed them (the verifier's conformance check reads logs so)."""
    tmp, dbc, join, _ = run
    events = read_pi_events(tmp / "run.log", dbc)
    for other in (read_pi_events(tmp / "run.blf"), read_pi_events(tmp / "run.asc", dbc)):
        assert [(e.kind, e.src, e.dst, e.label, e.copies) for e in other] == \
            [(e.kind, e.src, e.dst, e.label, e.copies) for e in events]
        assert [e.time for e in other] == pytest.approx([e.time for e in events], abs=1e-5)
    sent = [m for ep in join.eps.values() for m in ep.sent]
    expected = {}
    for a, ep in join.eps.items():
        for m in ep.sent:
            key = (a, getattr(m, "dst", None))
            expected.setdefault(key, []).append(
                "bcast" if isinstance(m, Broadcast) else "offer" if isinstance(m, Offer)
                else "taken")
    got = {}
    for e in events:
        got.setdefault((e.src, e.dst), []).append(e.kind)
    assert got == expected and sent
    assert any(e.copies > 1 for e in events)           # retransmissions are merged
    assert all(e.acked is not None and e.acked >= e.time for e in events if e.dst is not None)
    offers = [e.label for e in events if e.kind == "offer"]
    assert offers[0] == "#0 c3.1<c2.1>"                  # 'x<y>: the follower's fresh y


def test_endpoint_log_and_default_format(tmp_path) -> None:
    codec = load_interface(platoon(), "platoon")
    bus = SimBus(500_000)
    run_log = bus.log(str(tmp_path / "trace"))            # no suffix: candump
    a, b = bus.endpoint(1, codec), bus.endpoint(2, codec)
    with RunLog(tmp_path / "b.asc") as b_log:
        b.log = b_log
        a.send(Broadcast(1, (True,)), 0.0)
        bus.advance(0.1)
        b.poll(0.1)
    run_log.close()
    bus.close()
    assert run_log.path.name == "trace.log" and len(read_frames(run_log.path)) == 1
    [frame] = read_frames(tmp_path / "b.asc")             # what vehicle 2 received
    assert frame.arbitration_id == codec.encode_bcast(1, 0, (True,))[0]


def test_text_chart() -> None:
    evs = events_from_messages([
        (0.1, Broadcast(3, (True,))),
        (0.2, Offer(2, 3, 0, __import__("picc.runtime.values", fromlist=["Chan"]).Chan(3, 1),
                    ())),
        (0.3, Taken(3, 2, 0)),
    ])
    text = render_text(evs, vehicles=[1, 2, 3])
    lines = text.splitlines()
    assert lines[0].split() == ["time", "[s]", "V1", "V2", "V3"]
    assert lines[1].rstrip().endswith("bcast 'b<True>") and "*" in lines[1] and "o" in lines[1]
    assert "o----------->" in lines[2] and lines[2].endswith("offer 'c3.1")
    assert "<...........o" in lines[3] and lines[3].endswith("taken took 'c3.1")
    assert label_of(Taken(1, 2, 5)) == "#5"


def test_png_chart(tmp_path) -> None:
    out = tmp_path / "msc.png"
    render_png([MscEvent(0.1, "bcast", 3, None, "<c3.1>"), MscEvent(0.2, "offer", 2, 3, "c3.1")],
               str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_picc_can_decode_and_msc(run, capsys, tmp_path) -> None:
    tmp, dbc, _, n = run
    assert main(["can", "decode", str(tmp / "run.log"), "--dbc", str(dbc)]) == 0
    out = capsys.readouterr()
    lines = out.out.splitlines()
    assert len(lines) == n and all("not in the DBC" not in ln for ln in lines)
    assert "PI_BCAST_1 SA=3 PS=255" in lines[0]
    png = tmp_path / "chart.png"
    assert main(["can", "msc", str(tmp / "run.blf"), "--png", str(png)]) == 0
    out = capsys.readouterr()
    assert out.out.splitlines()[0].split()[2:] == ["V2", "V3"]
    assert png.exists()


def test_picc_can_bad_input(tmp_path, capsys) -> None:
    assert main(["can"]) == 2                                 # usage: no action
    capsys.readouterr()
    assert main(["can", "msc", str(tmp_path / "missing.log")]) == 2      # usage, as in check
    assert "error[F0001]" in capsys.readouterr().err
    bad = tmp_path / "x.txt"
    bad.write_text("hello")
    assert main(["can", "msc", str(bad)]) == 1
    assert "error[E0510]" in capsys.readouterr().err
    junk = tmp_path / "junk.log"
    junk.write_text("(0.1) can0 zzz#\nnot a frame\n")
    code = main(["can", "msc", str(junk)])
    err = capsys.readouterr().err
    assert code == 1 and f"{junk}:1:12: error[E0512]: `zzz` is not a CAN ID" in err
    dbc = tmp_path / "bad.dbc"
    dbc.write_text("BO_ nonsense")
    assert main(["can", "decode", str(junk), "--dbc", str(dbc)]) == 1
    assert "error[E0511]" in capsys.readouterr().err


def test_cantools_plot_reads_a_beacon_log(tmp_path) -> None:
    codec = load_interface(platoon(), "platoon")
    bus = SimBus(500_000)
    log = bus.log(str(tmp_path / "beacons.log"))
    a = bus.endpoint(1, codec)
    bus.endpoint(2, codec)
    for k in range(30):
        t = k * 0.1
        a.send_beacon(t, 10 + 25 * t, 0.0, 0.0, 25.0 + 0.1 * k, 0.1, 4.5, 1, "Leader")
        bus.advance(t + 0.05)
    log.close()
    bus.close()
    dbc = tmp_path / "platoon.dbc"
    dbc.write_text(render(platoon(), "platoon")["platoon.dbc"])
    out = tmp_path / "speed.png"
    subprocess.run([sys.executable, "-m", "cantools", "plot", "-m", hex(ids.FRAME_ID_MASK),
                    "-o", str(out), str(dbc), "PI_BEACON_KIN.Speed_mps"],
                   input=(tmp_path / "beacons.log").read_text(), capture_output=True,
                   text=True, check=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.read_bytes()[:4] == b"\x89PNG"
