"""``picc simulate``: summary, --json keys, --out files, errors and exit codes."""

from __future__ import annotations

import json
import os

from picc.cli.main import main

SHORT = ["--duration", "3", "--no-progress"]


def test_json_summary_has_the_documented_keys(capsys) -> None:
    assert main(["simulate", "examples/platoon/homogeneous.toml", "--json", "--seed", "3",
                 *SHORT]) == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("scenario", "seed", "sim_time_s", "wall_time_s", "vehicles", "joins",
                "collisions", "min_gap_m", "can", "per_vehicle", "per_join"):
        assert key in s
    assert s["seed"] == 3 and s["vehicles"] == 9 and s["sim_time_s"] == 3.0
    assert set(s["joins"]) >= {"requested", "completed", "aborted"}
    assert set(s["can"]) >= {"frames", "max_bus_load"}
    assert {"phases", "peak_gap_opened_m", "messages_used"} <= set(s["per_join"][0])


def test_out_dir_files(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "examples/platoon/heterogeneous.toml", "--out", str(out),
                 *SHORT]) == 0
    text = capsys.readouterr().out
    assert "heterogeneous: 9 vehicles" in text and "joins:" in text
    for name in ("trace.csv", "can.log", "summary.json", "gap_speed.png", "lateral.png",
                 "joins.png"):
        assert (out / name).stat().st_size > 0, name
    rows = (out / "trace.csv").read_text().splitlines()
    assert rows[0].startswith("time_s,vehicle,role,mode,leader,x_m")
    period = json.loads((out / "summary.json").read_text())["timing"]["control_period_s"]
    assert period == 0.1                               # the default (docs/simulator.md, "Time")
    assert len(rows) == 1 + 9 * (round(3 / period) + 1)   # every control period, every vehicle
    log = (out / "can.log").read_text().splitlines()
    assert log and log[0].startswith("(") and " v2v0 " in log[0] and "#" in log[0]
    assert (out / "gap_speed.png").read_bytes()[:4] == b"\x89PNG"


def test_can_log_formats_carry_the_same_frames(tmp_path, capsys) -> None:
    """--can-format asc / blf write Vector logs with the frames of the candump log,
    in simulated time (read back by picc.can.logs)."""
    from picc.can.logs import read_frames

    frames = {}
    for fmt in ("log", "asc", "blf"):
        out = tmp_path / fmt
        assert main(["simulate", "examples/platoon/homogeneous.toml", "--out", str(out),
                     "--can-format", fmt, *SHORT]) == 0
        assert f"can.{fmt}" in capsys.readouterr().out
        frames[fmt] = [(round(m.timestamp, 6), m.arbitration_id, bytes(m.data))
                       for m in read_frames(out / f"can.{fmt}")]
    assert frames["log"], "the run sent no CAN frame"
    assert frames["asc"] == frames["log"]
    assert frames["blf"] == frames["log"]


def test_bad_scenario_exits_1_with_located_errors(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[scenario]\nspec = "{os.path.abspath("examples/platoon/platoon.pi")}"\n'
                   'duration_s = 1\n\n[[vehicles]]\ncar = "tesla"\nrole = "Leader"\ns_m = 0\n'
                   'speed_m_s = 1\n', encoding="utf-8")
    assert main(["simulate", str(bad), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:6:1: error[S0010]: unknown car `tesla`" in err
    assert "Traceback" not in err


def test_missing_file_exits_2(capsys) -> None:
    assert main(["simulate", "no/such.toml"]) == 2
    assert "S0001" in capsys.readouterr().err
