"""picc sweep / picc falsify / [requirements]: campaigns on a real Dask
cluster and on the embedded one, resume, failing runs, STL robustness with
answers worked out by hand, falsification and its replay."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from picc.campaign.overrides import OverrideError, apply, parse_path, set_value
from picc.campaign.spec import load_campaign
from picc.campaign.stl import check, robustness, signal_names
from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
PAIR = DATA / "pair.toml"
BIN = Path(sys.executable).parent


def campaign(tmp: Path, body: str, name: str = "c.toml") -> Path:
    p = tmp / name
    p.write_text(f'[campaign]\nname = "t"\nscenario = "{PAIR}"\n' + body, encoding="utf-8")
    return p


def csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------ STL

T = [0.0, 0.1, 0.2, 0.3, 0.4]


@pytest.mark.parametrize("formula, sigs, expected", [
    # always: the least margin, min(5, 4, 3, 2.5, 3) - 2
    ("always (gap >= 2.0)", {"gap": [5, 4, 3, 2.5, 3]}, 0.5),
    ("always (gap >= 3.0)", {"gap": [5, 4, 3, 2.5, 3]}, -0.5),
    # eventually within 0.2 s sees samples 0, 0.1, 0.2: max(-1, -1, 1)
    ("eventually[0:0.2] (all_joined)", {"all_joined": [-1, -1, 1, 1, 1]}, 1.0),
    ("eventually[0:0.1] (all_joined)", {"all_joined": [-1, -1, 1, 1, 1]}, -1.0),
    # a conjunction is the least of its parts: min(0.5, 1)
    ("always (gap >= 2.0) and eventually[0:0.3] (all_joined)",
     {"gap": [5, 4, 3, 2.5, 3], "all_joined": [-1, -1, 1, 1, 1]}, 0.5),
    # a bounded always looks at its window only: min(5, 4) - 2 over [0, 0.1]
    ("always[0:0.1] (gap >= 2.0)", {"gap": [5, 4, 3, 2.5, 3]}, 2.0),
    # speeds: 20 - max(speed) as long as it never exceeds 20
    ("always (speed_L <= 20)", {"speed_L": [18, 19, 17, 16, 15]}, 1.0),
])
def test_robustness_matches_the_hand_computed_value(formula, sigs, expected):
    assert robustness(formula, T, sigs, 0.1) == pytest.approx(expected, abs=1e-12)


def test_formula_checks_name_the_problem():
    names = ["L", "p1.0"]
    assert "gap_p1_0" in signal_names(names)
    assert check("always (gap_p1_0 >= 2)", names) is None
    assert "unknown signal `gapp`" in check("always (gapp >= 2)", names)
    assert "not an STL formula" in check("always (gap >= ", names)
    assert check("   ", names) == "an empty formula"


def test_requirement_robustness_on_a_run_with_a_hand_computable_gap(tmp_path, capsys):
    """Two leaders cruising at 25 m/s, rear axles 30 m apart: the gap is
    30 − 3.55 (the Prius' front from its rear axle) − 0.75 (its rear overhang)
    = 25.7 m all along, so `always (gap >= 2)` has robustness 23.7, and
    `eventually[0:1] (speed_B < 20)` has 20 − 25 = −5."""
    sc = tmp_path / "two.toml"
    sc.write_text(f"""
[scenario]
spec = "{DATA.parent.parent.parent / 'examples/platoon/platoon.pi'}"
duration_s = 2.0
[defaults]
speed_m_s = 25.0
[[vehicles]]
name = "A"
car = "prius"
role = "Leader"
s_m = 130.0
[[vehicles]]
name = "B"
car = "prius"
role = "Leader"
s_m = 100.0
[requirements]
gap = "always (gap >= 2.0)"
slow = "eventually[0:1] (speed_B < 20)"
joined = "always (all_joined)"
""", encoding="utf-8")
    assert main(["simulate", str(sc), "--json"]) == 0
    reqs = json.loads(capsys.readouterr().out)["requirements"]
    assert reqs["gap"]["robustness"] == pytest.approx(23.7, abs=1e-9)
    assert reqs["gap"]["satisfied"] is True
    assert reqs["slow"]["robustness"] == pytest.approx(-5.0, abs=1e-9)
    assert reqs["slow"]["satisfied"] is False
    assert reqs["joined"]["robustness"] == 1.0          # no joiners: all joined
    assert main(["simulate", str(sc), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "requirement slow: VIOLATED, robustness -5" in text


@pytest.mark.parametrize("line, code, words", [
    ('bad = "always (gapp >= 2)"', "S0030", "unknown signal `gapp`"),
    ('bad = "always (gap >= "', "S0030", "not an STL formula"),
    ("bad = 3", "S0003", "must be an STL formula"),
])
def test_bad_requirements_in_a_scenario_are_diagnostics(tmp_path, line, code, words):
    sc = tmp_path / "bad.toml"
    sc.write_text(PAIR.read_text(encoding="utf-8").replace(
        "spec = \"../../../", f"spec = \"{DATA.parent.parent.parent}/") + line + "\n",
        encoding="utf-8")
    diags, sources = Diagnostics(), SourceMap()
    assert load_scenario(str(sc), diags, sources) is None
    shown = render_all(diags.sorted(), sources)
    n = len(sc.read_text(encoding="utf-8").splitlines())
    assert f"{sc}:{n}:1: error[{code}]" in shown and words in shown
    assert "^" in shown


# ------------------------------------------------------------ overrides

def test_dotted_keys_set_values_into_the_scenario_table():
    data = {"can": {"faults": []}, "vehicles": [{"car": "x5"}, {"car": "prius"}]}
    assert parse_path("can.faults[0].probability") == ["can", "faults", 0, "probability"]
    out = apply(data, {"vehicles[1].car": "czero", "can.faults[0].kind": "loss",
                       "can.faults[0].probability": 0.2, "radio.beacon_loss": 0.1})
    assert out["vehicles"][1]["car"] == "czero"
    assert out["can"]["faults"] == [{"kind": "loss", "probability": 0.2}]
    assert out["radio"] == {"beacon_loss": 0.1}
    assert data["vehicles"][1]["car"] == "prius"        # the base is not touched
    for bad, why in (("vehicles[5].car", "has 2 entries"), ("vehicles.car", "is not a table"),
                     ("can.faults[0]", "has 0 entries"), ("a..b", "not a dotted key"),
                     ("vehicles[0].car.x", "is not a table")):
        with pytest.raises(OverrideError, match=why.replace("[", r"\[")):
            set_value(apply(data, {}), bad, 1)


@pytest.mark.parametrize("body, code, words", [
    ('[axes]\n"vehicles[7].car" = ["x5"]\n', "C0006", "has 2 entries"),
    ("[axes]\nseed = []\n", "C0003", "has no values"),
    ("[axes]\nseed = { from = 5, to = 1 }\n", "C0003", "is below"),
    ("[axes]\nseed = { from = 1 }\n", "C0002", "needs `to`"),
    ('[axes]\nseed = "1-5"\n', "C0003", "must be an array"),
    ("[axis]\nseed = [1]\n", "C0004", "unknown key `axis`"),
    ('[falsify]\nbudget = "ten"\n', "C0003", "falsify.budget"),
    # the optimiser's population is 5 at least (a budget of 3 was a traceback)
    ("[falsify]\nbudget = 3\n", "C0003", "`falsify.budget` must be an integer >= 5"),
    ("[falsify]\npopulation = 4\n", "C0003", "`falsify.population` must be an integer >= 5"),
    ("[requirements]\nr = 1\n", "C0003", "STL formula"),
])
def test_campaign_errors_are_diagnostics(tmp_path, body, code, words):
    p = campaign(tmp_path, body)
    diags, sources = Diagnostics(), SourceMap()
    assert load_campaign(str(p), diags, sources) is None
    shown = render_all(diags.sorted(), sources)
    assert f"error[{code}]" in shown and words in shown and str(p) in shown


def test_missing_base_scenario_and_unsweepable_range(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text('[campaign]\nscenario = "nope.toml"\n', encoding="utf-8")
    assert main(["sweep", str(p)]) == 1
    err = capsys.readouterr().err
    assert "error[C0005]" in err and "Traceback" not in err
    p = campaign(tmp_path, '[axes]\n"defaults.speed_m_s" = { from = 20.0, to = 30.0 }\n')
    assert main(["sweep", str(p)]) == 1
    err = capsys.readouterr().err
    assert f"{p}:5:1: error[C0003]: axis `defaults.speed_m_s` is a continuous range" in err
    assert "give `steps`" in err


def test_axes_enumerate_every_combination_in_order(tmp_path):
    p = campaign(tmp_path, """
[axes]
seed = { from = 1, to = 2 }
"vehicles[0].speed_profile.decel_m_s2" = { from = 2.0, to = 6.0, steps = 3 }
"radio.beacon_loss" = { from = 0.0, to = 0.3, step = 0.1 }
[axes.mix.variants.same]
"vehicles[1].car" = "x5"
[axes.mix.variants.small]
"vehicles[1].car" = "czero"
"defaults.speed_m_s" = 20.0
""")
    c = load_campaign(str(p), Diagnostics(), SourceMap())
    assert c is not None
    runs = c.runs()
    assert len(runs) == 2 * 3 * 4 * 2
    assert [r.values for r in runs[:3]] == [(1, 2.0, 0.0, "same"), (1, 2.0, 0.0, "small"),
                                           (1, 2.0, 0.1, "same")]
    assert [r.values[2] for r in runs[:8:2]] == [0.0, 0.1, 0.2, 0.3]   # not 0.30000000000000004
    assert runs[1].overrides == {"scenario.seed": 1,
                                 "vehicles[0].speed_profile.decel_m_s2": 2.0,
                                 "radio.beacon_loss": 0.0,
                                 "vehicles[1].car": "czero", "defaults.speed_m_s": 20.0}
    assert len({r.key for r in runs}) == len(runs)


# ---------------------------------------------------------------- sweeps

SMALL = """
[set]
duration_s = 2.0
[axes]
seed = { from = 1, to = 2 }
"vehicles[1].car" = ["czero", "trabant"]
"vehicles[0].speed_profile.decel_m_s2" = [3.0, 9.0]
"""


def sweep(*args: str) -> int:
    return main(["sweep", *args, "--no-progress"])


def test_a_failing_run_is_a_row_with_its_error(tmp_path):
    p = campaign(tmp_path, SMALL)
    assert sweep(str(p), "--out", str(tmp_path / "o"), "--workers", "0") == 0
    rows = csv_rows(tmp_path / "o" / "results.csv")
    assert len(rows) == 8
    assert [r["run"] for r in rows] == [str(i) for i in range(8)]
    bad = [r for r in rows if r["vehicles[1].car"] == "trabant"]
    good = [r for r in rows if r["vehicles[1].car"] == "czero"]
    assert len(bad) == 4 and all(r["status"] == "error" for r in bad)
    assert all("S0010" in r["error"] and "trabant" in r["error"] for r in bad)
    assert all(r["min_gap_m"] == "" for r in bad)
    assert all(r["status"] == "ok" and float(r["min_gap_m"]) > 0 for r in good)
    # the requirement's robustness is a column
    assert all(float(r["req_safe_gap"]) > 0 for r in good)
    report = (tmp_path / "o" / "report.txt").read_text(encoding="utf-8")
    assert "8 runs, 4 ok, 4 failed" in report and "unknown car `trabant`" in report
    t = pq.read_table(tmp_path / "o" / "results.parquet")
    assert t.num_rows == 8 and t.column("status").to_pylist().count("error") == 4


def test_a_run_that_raises_is_a_row_and_the_campaign_goes_on(tmp_path, monkeypatch):
    from picc.sim import loop
    real = loop.run

    def flaky(sc, ctl, **kw):
        if sc.seed == 2:
            raise RuntimeError("the plant blew up")
        return real(sc, ctl, **kw)
    monkeypatch.setattr(loop, "run", flaky)
    p = campaign(tmp_path, "[set]\nduration_s = 1.0\n[axes]\nseed = [1, 2, 3]\n")
    assert sweep(str(p), "--out", str(tmp_path / "o"), "--workers", "0") == 0
    rows = csv_rows(tmp_path / "o" / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert rows[1]["error"] == "RuntimeError: the plant blew up"
    recs = [json.loads(x) for x in (tmp_path / "o" / "runs.jsonl").read_text().splitlines()]
    assert "Traceback" in recs[1]["traceback"] and "flaky" in recs[1]["traceback"]


def test_resume_after_an_interrupted_campaign(tmp_path):
    # runs of 120 s of simulated time: with runs of 2 s the eight took less
    # time than the poll below needs to see three done and send the signal,
    # so the campaign ended before it was interrupted; 30 s were enough
    # until the simulator's loop became twice as fast
    p = campaign(tmp_path, SMALL.replace('"trabant"', '"x5"')
                 .replace("duration_s = 2.0", "duration_s = 120.0"))
    # on a loaded machine the signal can land outside the engine's loop (the
    # generic "picc: interrupted"); such a try is started again, up to three
    for attempt in range(3):
        out = tmp_path / f"o{attempt}"
        proc = subprocess.Popen([str(BIN / "picc"), "sweep", str(p), "--out", str(out),
                                 "--workers", "0", "--no-progress"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        runs = out / "runs.jsonl"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.is_file() and len(runs.read_text(encoding="utf-8").splitlines()) >= 3:
                break
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)       # Ctrl-C: the run in flight is given up
        err = proc.communicate(timeout=60)[1].decode()
        if "interrupted with" in err:
            break
    assert proc.returncode == 130, err
    assert "interrupted with" in err and "the same command again resumes" in err
    assert "Traceback" not in err
    first = [json.loads(x)["key"] for x in runs.read_text(encoding="utf-8").splitlines()]
    assert 3 <= len(first) < 8, "the campaign was not interrupted part-way"
    r = subprocess.run([str(BIN / "picc"), "sweep", str(p), "--out", str(out), "--workers",
                        "0", "--no-progress"], capture_output=True, text=True, timeout=300,
                       check=False)
    assert r.returncode == 0, r.stderr
    assert f"resuming: {len(first)} of 8 runs already done" in r.stderr
    keys = [json.loads(x)["key"] for x in runs.read_text(encoding="utf-8").splitlines()]
    assert len(keys) == 8 and len(set(keys)) == 8 and keys[:len(first)] == first
    # the table is the one an uninterrupted campaign gives
    assert sweep(str(p), "--out", str(tmp_path / "fresh"), "--workers", "0") == 0
    assert (out / "results.csv").read_text() == (tmp_path / "fresh" / "results.csv").read_text()
    # once finished, running it again runs nothing
    assert sweep(str(p), "--out", str(out), "--workers", "0") == 0
    assert len(runs.read_text(encoding="utf-8").splitlines()) == 8


def test_a_torn_last_record_is_run_again(tmp_path):
    """A process killed while writing leaves half a line: that run is not done."""
    from picc.campaign.engine import read_records
    (tmp_path / "runs.jsonl").write_text('{"key": "a", "status": "ok"}\n{"key": "b", "sta',
                                         encoding="utf-8")
    assert set(read_records(tmp_path)) == {"a"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, stopped after."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard",
                               "--idle-timeout", "300s"], cwd=tmp_path, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for k in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                 "--no-dashboard", "--death-timeout", "60",
                 "--local-directory", str(tmp_path / f"w{k}")], cwd=tmp_path, env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        deadline = time.monotonic() + 90
        with Client(addr, timeout="60s") as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, "the workers did not join in time"
                time.sleep(0.2)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


def test_same_table_on_a_dask_cluster_and_on_the_embedded_one(tmp_path, dask_cluster, capsys):
    p = campaign(tmp_path, SMALL)
    assert sweep(str(p), "--out", str(tmp_path / "remote"), "--scheduler", dask_cluster) == 0
    assert sweep(str(p), "--out", str(tmp_path / "local")) == 0          # the embedded default
    tables = {k: (tmp_path / k / "results.csv").read_text(encoding="utf-8")
              for k in ("remote", "local")}
    assert tables["remote"] == tables["local"]
    rows = csv_rows(tmp_path / "remote" / "results.csv")
    assert len(rows) == 8 and sum(r["status"] == "ok" for r in rows) == 4
    # identical traces, not only identical figures
    assert len({r["trace_sha256"] for r in rows if r["status"] == "ok"}) >= 2
    pr = pq.read_table(tmp_path / "remote" / "results.parquet")
    assert pr.equals(pq.read_table(tmp_path / "local" / "results.parquet"))
    # more runs than the engine keeps in flight: each comes back once
    from distributed import Client

    from picc.campaign.engine import base_of, execute, run_batch
    c = load_campaign(str(p), Diagnostics(), SourceMap())
    got: list[dict] = []
    with Client(dask_cluster, timeout="30s") as client:
        execute(base_of(c), c.runs(), client, got.append, window=3)
        # short runs go several to a task: the same records, in order
        batch = client.submit(run_batch, base_of(c), [(r.index, r.key, r.overrides)
                                                      for r in c.runs()[:3]]).result()
    assert [r["index"] for r in batch] == [0, 1, 2]
    assert [r.get("trace_sha256") for r in batch] == [
        r["trace_sha256"] or None for r in rows[:3]]
    assert sorted(r["index"] for r in got) == list(range(8))
    assert {r["index"]: r.get("trace_sha256", "") for r in got} == {
        int(r["run"]): r["trace_sha256"] for r in rows}
    # the falsifier's population goes to the same cluster, with the outcome of
    # the same search in this process
    fz = DATA / "pair_falsify.toml"
    capsys.readouterr()
    got = []
    for how in (["--scheduler", dask_cluster], ["--workers", "0"]):
        assert main(["falsify", str(fz), "--budget", "5", "--json", "--no-progress",
                     "--out", str(tmp_path / how[0][2:]), *how]) == 0
        got.append(json.loads(capsys.readouterr().out))
    assert got[0]["simulations"] == 5
    assert got[0]["robustness"] == got[1]["robustness"] and got[0]["values"] == got[1]["values"]


def test_the_embedded_clusters_workers_do_not_watch_themselves():
    """The embedded cluster's workers run with the profiler off and the
    monitors slowed (picc.campaign.engine.EMBEDDED_CONFIG), and so does the
    submitting process's scheduler: it is what the campaign's speed rests on."""
    import dask
    import distributed  # noqa: F401 - loads Dask's distributed configuration

    from picc.campaign.engine import EMBEDDED_CONFIG, cluster

    def seen(dask_worker) -> dict:
        import dask
        w = dask_worker
        return {"config": {k: dask.config.get(k) for k in EMBEDDED_CONFIG},
                "profiling": "profile" in w.periodic_callbacks,
                "tick_ms": w.periodic_callbacks["tick"].callback_time}

    before = {k: dask.config.get(k) for k in EMBEDDED_CONFIG}
    with cluster(2, None) as client:
        got = client.run(seen)
        sched_tick = client.run_on_scheduler(
            lambda dask_scheduler: dask_scheduler.periodic_callbacks["tick"].callback_time)
    assert len(got) == 2
    for w in got.values():
        assert w["config"] == EMBEDDED_CONFIG
        assert not w["profiling"]                        # no sampling of the runs' stacks
        assert w["tick_ms"] == 1000
    assert sched_tick == 1000
    # the settings are the cluster's own: the caller's configuration is left as it was
    assert {k: dask.config.get(k) for k in EMBEDDED_CONFIG} == before


def test_the_embedded_clusters_workers_start_warm(tmp_path, monkeypatch):
    """On Linux the embedded cluster forks its workers from this process once
    it has been warmed for the campaign (picc.campaign.worker.warm): before
    any run, each worker has the spec's compiled controllers loaded.  Spawned
    workers (macOS, Windows) start cold and give the same records."""
    from picc.campaign import engine
    from picc.campaign.engine import base_of, cluster, execute, start_method
    from picc.sim import compiled
    # a spec of its own (a new comment, a new cache key): nothing has loaded it yet
    spec = tmp_path / "platoon.pi"
    spec.write_text(f"# {tmp_path.name}\n" + (ROOT / "examples/platoon/platoon.pi").read_text(
        encoding="utf-8"), encoding="utf-8")
    pair = tmp_path / "pair.toml"
    pair.write_text(PAIR.read_text(encoding="utf-8").replace(
        'spec = "../../../examples/platoon/platoon.pi"', 'spec = "platoon.pi"'), encoding="utf-8")
    p = tmp_path / "c.toml"
    p.write_text(f'[campaign]\nname = "t"\nscenario = "{pair}"\n' + SMALL, encoding="utf-8")
    c = load_campaign(str(p), Diagnostics(), SourceMap())
    assert c is not None
    base, runs = base_of(c), c.runs()
    before = sorted(compiled._LOADED)

    def loaded_since(before: list[str]) -> list[str]:
        from picc.sim import compiled
        return sorted(set(compiled._LOADED) - set(before))

    assert start_method() == ("fork" if sys.platform.startswith("linux") else "spawn")
    records: dict[str, list] = {}
    for how in ("fork", "spawn"):
        if how == "fork" and start_method() != "fork":
            continue
        monkeypatch.setattr(engine, "start_method", lambda how=how: how)
        got: list[dict] = []
        with cluster(2, None, base) as client:
            seen = client.run(loaded_since, before)
            execute(base, runs, client, got.append)
        assert len(seen) == 2
        if how == "fork":
            new = sorted(set(compiled._LOADED) - set(before))  # warm() loaded it here
            assert len(new) == 1
        assert all(v == (new if how == "fork" else []) for v in seen.values()), (how, seen)
        records[how] = sorted((r["index"], r["status"], r.get("trace_sha256")) for r in got)
    assert len({tuple(v) for v in records.values()}) == 1
    assert len(next(iter(records.values()))) == len(runs)
    assert sum(r[1] == "ok" for r in next(iter(records.values()))) == 4
    # outside Linux, no fork
    monkeypatch.undo()
    monkeypatch.setattr(sys, "platform", "darwin")
    assert start_method() == "spawn"


# ------------------------------------------------------------- falsify

def test_falsify_finds_the_violation_and_its_toml_replays_it(tmp_path, capsys):
    """The X5 ahead brakes anywhere from 2 to 10.57 m/s²; the C-Zero behind
    it brakes at 7.46 m/s² at most, so a hard enough braking closes the gap
    below 2 m.  Ten simulations find it, and the written scenario replays
    the same robustness."""
    out = tmp_path / "f"
    assert main(["falsify", str(DATA / "pair_falsify.toml"), "--workers", "0", "--json",
                 "--no-progress", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["violated"] is True and res["robustness"] < 0
    assert res["simulations"] <= 10
    decel = res["values"]["vehicles[0].speed_profile.decel_m_s2"]
    assert 7.46 < decel <= 10.57
    evals = (out / "evaluations.csv").read_text(encoding="utf-8").splitlines()
    assert len(evals) == 1 + res["simulations"]
    worst = Path(res["worst"])
    rep = subprocess.run([str(BIN / "picc"), "simulate", str(worst), "--json"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False)
    assert rep.returncode == 0, rep.stderr
    again = json.loads(rep.stdout)["requirements"]["safe_gap"]
    assert again["robustness"] == res["robustness"] and again["satisfied"] is False
    assert f"decel_m_s2 = {decel!r}" in worst.read_text(encoding="utf-8")


@pytest.mark.parametrize("args, words", [
    (["--requirement", "nope"], "no requirement `nope`"),
    (["--budget", "2"], "--budget must be >= 5"),
    (["--workers", "-1"], "--workers must be >= 0"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
])
def test_falsify_usage_errors(capsys, args, words):
    assert main(["falsify", str(DATA / "pair_falsify.toml"), *args]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_the_report_counts_one_run_in_the_singular(tmp_path):
    p = campaign(tmp_path, '[set]\n"scenario.duration_s" = 2.0\n[axes]\nseed = [4, 5]\n')
    assert sweep(str(p), "--out", str(tmp_path / "o"), "--workers", "0") == 0
    report = (tmp_path / "o" / "report.txt").read_text(encoding="utf-8")
    assert "t: 2 runs, 2 ok, 0 failed" in report
    assert "4: 1 run, joins" in report and "5: 1 run, joins" in report    # by seed
    assert not re.search(r"(?<![/\d])1 runs", report), report


# ------------------------------------------------------------------ protocols and faults

def test_settle_time_is_when_the_last_join_ended() -> None:
    from picc.campaign.worker import settle_time

    def join(status: str, done: float | None = None, aborted: float | None = None,
             requested: float | None = 3.0) -> dict:
        return {"status": status, "phases": {"total_s": done}, "aborted_at_s": aborted,
                "requested_at_s": requested}
    assert settle_time({"per_join": []}) == 0.0
    assert settle_time({"per_join": [join("completed", 21.5),
                                      join("aborted", aborted=30.25)]}) == 30.25
    assert settle_time({"per_join": [join("completed", 41.0),
                                      join("aborted", aborted=30.25)]}) == 41.0
    assert settle_time({"per_join": [join("completed", 21.5), join("unfinished")]}) is None


def test_a_campaign_over_protocols_and_faults_reports_them_side_by_side(tmp_path) -> None:
    # an axis of specs (variants setting scenario.spec), as examples/platoon/faults.toml
    p = tmp_path / "f.toml"
    p.write_text(f'''[campaign]
name = "pf"
scenario = "{ROOT / 'examples/platoon/homogeneous.toml'}"
[set]
"scenario.duration_s" = 30.0
[axes.protocol.variants.paper]
"scenario.spec" = "platoon.pi"
[axes.protocol.variants.robust]
"scenario.spec" = "robust.pi"
[axes.fault.variants.none]
"can.faults" = []
[axes.fault.variants.loss50]
"can.faults" = [{{ kind = "loss", probability = 0.5 }}]
[axes]
seed = [1]
''', encoding="utf-8")
    d = Diagnostics()
    c = load_campaign(str(p), d, SourceMap())
    assert c is not None
    assert {Path(f).name for f in c.files} >= {"platoon.pi", "robust.pi"}  # both go to workers
    assert sweep(str(p), "--out", str(tmp_path / "o"), "--workers", "0") == 0
    rows = csv_rows(tmp_path / "o" / "results.csv")
    assert [(r["protocol"], r["fault"]) for r in rows] == [
        ("paper", "none"), ("paper", "loss50"), ("robust", "none"), ("robust", "loss50")]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert len({r["trace_sha256"] for r in rows}) == 4
    for r in rows:          # settled when no join is left unfinished, after the last one
        if int(r["joins_unfinished"]):
            assert r["settle_s"] == ""
        else:
            assert float(r["settle_s"]) >= float(r["join_time_max_s"] or 0.0)
    report = (tmp_path / "o" / "report.txt").read_text(encoding="utf-8")
    lines = [ln.strip() for ln in report.splitlines()]
    head = lines.index("by protocol, fault:")
    assert [ln.split(":")[0] for ln in lines[head + 1:head + 5]] == [
        "paper, none", "paper, loss50", "robust, none", "robust, loss50"]     # the file's order
    for r, ln in zip(rows, lines[head + 1:head + 5]):
        assert (f"joins {r['joins_completed']}/{r['joins_requested']} completed, "
                f"{r['joins_aborted']} aborted, {r['joins_unfinished']} unfinished") in ln
    # joins by protocol and fault; no robustness plot against a non-numeric axis
    assert (tmp_path / "o" / "joins.png").is_file()
    assert not (tmp_path / "o" / "robustness.png").exists()


@pytest.mark.parametrize("name", ["faults.toml", "faults_silent.toml"])
def test_the_shipped_fault_campaigns_check(name: str) -> None:
    d = Diagnostics()
    sources = SourceMap()
    c = load_campaign(str(ROOT / "examples/platoon" / name), d, sources)
    assert c is not None, render_all(d, sources)
    runs = c.runs()
    assert len(runs) == {"faults.toml": 1600, "faults_silent.toml": 400}[name]
    assert {Path(f).name for f in c.files} >= {"platoon.pi", "robust.pi"}


def test_the_report_leaves_the_fastest_axes_out_when_groups_are_too_many() -> None:
    from picc.campaign.aggregate import GROUPS_MAX, _group_axes
    d = Diagnostics()
    c = load_campaign(str(ROOT / "examples/platoon/faults_silent.toml"), d, SourceMap())
    assert c is not None
    names = [a.name for a in c.axes]
    recs = [dict(zip(names, r.values)) for r in c.runs()]
    # protocol x vehicle x time is 80 groups: the time (the last axis) is left out
    assert 2 * 8 * 5 > GROUPS_MAX >= 2 * 8
    assert _group_axes(c, recs) == ["protocol", "events[0].vehicle"]


def _root_in_child(base, conn) -> None:
    from picc.campaign.worker import _root
    conn.send(str(_root(base)))
    conn.close()


def test_a_forked_worker_lays_out_its_own_files() -> None:
    # forked workers inherit the warmed parent's table of folders; sharing
    # one, two of them running the same run (a warm-up, a retried task)
    # overwrote and deleted each other's scenario file (S0002 in a run)
    import multiprocessing

    from picc.campaign.engine import base_of
    from picc.campaign.worker import _root
    d = Diagnostics()
    c = load_campaign(str(ROOT / "examples/platoon/campaign.toml"), d, SourceMap())
    assert c is not None
    base = base_of(c)
    mine = _root(base)
    assert _root(base) == mine                       # once per process
    ctx = multiprocessing.get_context("fork")
    theirs = []
    for _ in range(2):
        here, there = ctx.Pipe()
        p = ctx.Process(target=_root_in_child, args=(base, there))
        p.start()
        theirs.append(here.recv())
        p.join(30)
    assert len({str(mine), *theirs}) == 3
    assert all((Path(t) / c.scenario_path.lstrip("/")).parent.is_dir() for t in theirs)


def test_runs_go_singly_until_timed_then_several_to_a_task(tmp_path) -> None:
    """The engine sends two single runs per worker thread until runs have come
    back with their times, then short runs several to a task, smaller towards
    the end; every run comes back once."""
    from distributed import Client, LocalCluster

    from picc.campaign.engine import base_of, execute
    p = campaign(tmp_path, '[set]\nduration_s = 1.0\n[axes]\nseed = { from = 1, to = 24 }\n')
    c = load_campaign(str(p), Diagnostics(), SourceMap())
    assert c is not None
    got: list[dict] = []
    sizes: list[int] = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as lc, Client(lc) as client:
        submit = client.submit

        def counting(fn, base, batch, **kw):
            sizes.append(len(batch))
            return submit(fn, base, batch, **kw)

        client.submit = counting          # type: ignore[method-assign]
        execute(base_of(c), c.runs(), client, got.append)
    assert sorted(r["index"] for r in got) == list(range(24))
    assert all(r["status"] == "ok" for r in got)
    assert sum(sizes) == 24
    singles = next(k for k, n in enumerate(sizes) if n > 1)
    # two threads: two single runs each, and one more for each run back before
    # both threads' runs are timed -- not a whole window of them
    assert 4 <= singles <= 5, sizes
    assert sizes[singles] > 1 and sizes[-1] <= sizes[singles], sizes   # smaller at the end
    assert len(sizes) < 24
