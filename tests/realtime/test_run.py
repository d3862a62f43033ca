"""``picc run``: three processes (leader, follower, joiner) over a ``picc hub`` on
127.0.0.1 complete a join in real time on replayed observations; overruns
under an artificial load; SIGINT/SIGTERM stop it cleanly; sinks, logs, errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from picc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "examples" / "platoon" / "platoon.pi"
PICC = [sys.executable, "-m", "picc"]
SPEED = 4.0               # replay: trace seconds per second
PERIOD_S = 0.025          # so that a period covers the trace's 0.1 s, as recorded
JOIN_BOUND_S = 1.0        # the join may finish this much later than the recording says
# the joiner broadcasts once, at its first period: the follower must be listening
# by then (in the simulator it steps first in every period), so the joiner starts
# a few periods after time 0 (the replay and the periods' grid stay shared)
JOINER_DELAY_S = 0.2
START_TIMEOUT_S = 180.0   # start-up of three processes on a loaded machine
TRIO = f"""
[scenario]
name = "trio"
spec = "{SPEC}"
duration_s = 30.0
seed = 1

[defaults]
car = "prius"
speed_m_s = 25.0

[[vehicles]]
name = "L"
role = "Leader"
s_m = 200.0

[[vehicles]]
name = "F1"
role = "Follower"
leader = "L"
s_m = 185.7

[[vehicles]]
name = "J1"
role = "Joiner"
lane = 1
s_m = 189.7
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _wait_for(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def _start_hub() -> tuple[subprocess.Popen, str]:
    hub = subprocess.Popen([*PICC, "hub", "--port", "0", "--json", "--duration", "600"],
                           stdout=subprocess.PIPE,
                           text=True, env=_env(), cwd=ROOT)
    line = hub.stdout.readline()
    assert "serving a CAN bus on 127.0.0.1:" in line, line
    return hub, line.split(" on ")[1].split()[0]


def test_three_processes_complete_a_join_in_real_time(tmp_path, capsys) -> None:
    scenario = tmp_path / "trio.toml"
    scenario.write_text(TRIO)
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "rec"), "--json",
                 "--no-progress"]) == 0
    recorded = json.loads(capsys.readouterr().out)
    (join,) = recorded["per_join"]
    assert join["status"] == "completed"
    join_at = join["phases"]["total_s"] / SPEED           # when the recording has it done
    hub, channel = _start_hub()
    procs: dict[str, subprocess.Popen] = {}
    try:
        for v in ("L", "F1", "J1"):
            procs[v] = subprocess.Popen(
                [*PICC, "run", str(scenario), "--vehicle", v, "--channel", channel,
                 "--observations", f"replay:{tmp_path / 'rec' / 'trace.csv'}",
                 "--replay-speed", str(SPEED), "--period", str(PERIOD_S),
                 "--log", str(tmp_path / f"{v}.jsonl"), "--start-at", "-", "--json",
                 "--delay", str(JOINER_DELAY_S if v == "J1" else 0.0)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True, env=_env(), cwd=ROOT)
        _wait_for(lambda: all(any(r["event"] == "ready" for r in _log(tmp_path / f"{v}.jsonl"))
                              or procs[v].poll() is not None for v in procs),
                  START_TIMEOUT_S, "the three vehicles to be ready")
        start = time.time() + 0.2                          # one time 0 for all three
        for p in procs.values():
            assert p.poll() is None, p.communicate()
            p.stdin.write(f"{start!r}\n")
            p.stdin.flush()
        reports = {}
        for v, p in procs.items():
            out, err = p.communicate(timeout=60)
            assert p.returncode == 0, err
            reports[v] = json.loads(out)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        hub.send_signal(signal.SIGTERM)
        hub_out, _ = hub.communicate(timeout=30)
    assert hub.returncode == 0
    hub_stats = json.loads(hub_out.splitlines()[-1])
    assert hub_stats["clients_seen"] == 3 and hub_stats["bad_records"] == 0
    assert hub_stats["frames"] >= recorded["can"]["frames"] // 2
    addr = {v["name"]: v["address"] for v in recorded["per_vehicle"]}
    lead, fol, joi = reports["L"], reports["F1"], reports["J1"]
    # the join: the joiner became a follower of L, the follower now follows the joiner
    assert joi["role_at_start"] == "Joiner" and joi["role_at_end"] == "Follower"
    assert joi["leader_at_end"] == addr["L"] and fol["leader_at_end"] == addr["J1"]
    assert lead["role_at_end"] == "Leader" and fol["mode_at_end"] == "Follow"
    ((t_join, role),) = joi["role_changes"]
    assert role == "Follower" and t_join <= join_at + JOIN_BOUND_S, (t_join, join_at)
    for r in reports.values():
        assert r["stopped_by"] == "the end of the replay"
        assert r["periods"] > 0.8 * (30.0 / SPEED) / PERIOD_S
        assert r["endpoint"]["failed"] == 0 and sum(r["endpoint"]["dropped"].values()) == 0
    # the π-level events of the join, in the joiner's log
    events = _log(tmp_path / "J1.jsonl")
    kinds = [(e["event"], e.get("name")) for e in events]
    assert ("bcast", None) in kinds and ("service", "join_ok") in kinds
    assert ("role", "Follower") in kinds and kinds[0] == ("ready", None)
    assert events[-1]["event"] == "stop"
    modes = [e["to"] for e in events if e["event"] == "mode"]
    assert modes[:3] == ["JoinerHA/InitiateJoin", "JoinerHA/WaitForSpace", "JoinerHA/Merge"]


def _run_proc(tmp_path: Path, name: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*PICC, "run", str(SPEC), "--role", "Leader", "--address", "1",
         "--interface", "virtual", "--channel", f"picc-test-{name}",
         "--observations", "tests.realtime.plugins:slow", "--period", "0.05",
         "--duration", "60", "--log", str(tmp_path / f"{name}.jsonl"), "--json", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_overruns_are_counted_under_load_and_a_signal_stops_it(tmp_path, sig) -> None:
    """Every fourth period the source sleeps 2.5 periods: each such period is an
    overrun and the period start it covers is skipped; then the signal ends the
    run within a period, with the report."""
    p = _run_proc(tmp_path, sig.name)
    log = tmp_path / f"{sig.name}.jsonl"
    try:
        _wait_for(lambda: sum(r["event"] == "overrun" for r in _log(log)) >= 3
                  or p.poll() is not None, START_TIMEOUT_S, "three overruns")
        t0 = time.monotonic()
        p.send_signal(sig)
        out, err = p.communicate(timeout=30)
        stop_took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    rep = json.loads(out)
    assert rep["stopped_by"] == "signal" and stop_took < 10
    records = _log(log)
    overruns = [r for r in records if r["event"] == "overrun"]
    assert rep["overruns"] == len(overruns) >= 3
    assert all(r["took_s"] > 0.05 for r in overruns)
    assert rep["overruns"] >= rep["periods"] // 4 - 1      # at least every loaded period
    assert rep["skipped_periods"] >= rep["overruns"] // 2
    assert rep["worst_step_s"] >= 2.5 * 0.05
    assert records[-1]["event"] == "stop" and records[-1]["stopped_by"] == "signal"


def test_commands_go_to_the_sinks_and_static_observations(tmp_path, capsys, monkeypatch) -> None:
    sink = tmp_path / "sink.jsonl"
    monkeypatch.setenv("PICC_TEST_SINK", str(sink))
    monkeypatch.syspath_prepend(str(ROOT))
    cmds = tmp_path / "cmds.jsonl"
    base = ["run", str(SPEC), "--role", "Follower", "--address", "2", "--leader", "1",
            "--param", "d_x=12", "--interface", "virtual", "--channel", "picc-test-sink",
            "--observations", "static:speed=20,dist_x=12,dist_y=0", "--period", "0.02",
            "--duration", "0.3"]
    assert main([*base, "--commands", f"jsonl:{cmds}", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    lines = [json.loads(x) for x in cmds.read_text().splitlines()]
    assert len(lines) == rep["periods"] > 5
    assert lines[0]["automaton"] == "FollowerHA" and lines[0]["mode"] == "Follow"
    assert lines[0]["longitudinal"] == {"law": "f_x", "target": "V1"}
    assert ["keep_dist", []] in lines[-1]["commands"]
    assert rep["leader_at_end"] == 1 and rep["overruns"] >= 0
    assert main([*base, "--commands", "tests.realtime.plugins:record"]) == 0
    text = capsys.readouterr().out
    assert "picc run: vehicle 2, Follower -> Follower (FollowerHA/Follow), leader 1" in text
    got = [json.loads(x) for x in sink.read_text().splitlines()]
    assert got and all(g[1] == 2 and g[2] == "Follow" for g in got)


@pytest.mark.parametrize("args, code, message", [
    (["--interface", "no-such-bus"], 2, "--interface no-such-bus"),
    (["--period", "0"], 2, "--period must be > 0"),
    (["--address", "300"], 2, "--address must be a bus address in 0..253"),
    (["--role", "Pilot"], 2, "--role: 'Pilot' of the spec's roles: Leader, Follower, Joiner"),
    (["--param", "d_z=3"], 2, "--param d_z: not a parameter of the spec's automata"),
    (["--param", "d_x"], 2, "expected NAME=NUMBER"),
    (["--observations", "static:speed=fast"], 2, "expected NAME=NUMBER pairs"),
    (["--observations", "replay:trace.csv"], 2, "needs the scenario the trace came from"),
    (["--observations", "no_such_module_xyz:make"], 2, "cannot import 'no_such_module_xyz'"),
    (["--observations", "tests.realtime.plugins:not_a_source"], 2, "no observe(name, *args)"),
    (["--commands", "jsonl:/no/such/dir/x.jsonl"], 2,
     "--commands jsonl:/no/such/dir/x.jsonl: cannot write"),
    (["--start-at", "soon"], 2, "--start-at 'soon'"),
    (["--delay", "-1"], 2, "--delay must be >= 0"),
    (["--channel", "127.0.0.1:1"], 1, "cannot reach a picc hub at 127.0.0.1:1"),
])
def test_bad_arguments_are_clear_errors(capsys, monkeypatch, args, code, message) -> None:
    monkeypatch.syspath_prepend(str(ROOT))
    base = {"--role": "Leader", "--address": "1", "--observations": "static:speed=1",
            "--interface": "picc-tcp", "--channel": "127.0.0.1:1", "--duration": "0.1"}
    for k, v in zip(args[::2], args[1::2]):
        base[k] = v
    argv = ["run", str(SPEC)] + [x for kv in base.items() for x in kv]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_failing_source_ends_the_run_with_a_report(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT))
    log = tmp_path / "log.jsonl"
    assert main(["run", str(SPEC), "--role", "Leader", "--address", "1", "--interface",
                 "virtual", "--channel", "picc-test-fail", "--observations",
                 "tests.realtime.plugins:failing", "--period", "0.02", "--duration", "5",
                 "--log", str(log)]) == 1
    out, err = capsys.readouterr()
    assert "stopped by error: OSError: sensor bus unplugged" in out and "periods: 2 of" in out
    assert "picc run: stopped by an error: OSError: sensor bus unplugged" in err
    assert "Traceback" not in err
    records = [json.loads(x) for x in log.read_text().splitlines()]
    assert [r["event"] for r in records[-2:]] == ["error", "stop"]


def test_scenario_vehicle_errors(tmp_path, capsys) -> None:
    scenario = tmp_path / "trio.toml"
    scenario.write_text(TRIO)
    assert main(["run", str(scenario), "--observations", "static:speed=1"]) == 2
    assert "--vehicle: give one of the scenario's vehicles: L, F1, J1" in capsys.readouterr().err
    assert main(["run", str(scenario), "--vehicle", "L", "--role", "Leader",
                 "--observations", "static:speed=1"]) == 2
    assert "give --vehicle NAME instead" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["run", str(scenario), "--vehicle", "L",
                 "--observations", f"replay:{bad}"]) == 2
    assert "not a picc simulate trace" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "none.toml"), "--observations", "static:speed=1"]) == 2
    assert "no such file" in capsys.readouterr().err
