"""Every scenario number has a range (docs/simulator.md, "Ranges"), checked
before anything runs (issue 16): each value outside it is one S0003 naming
the key, the range and the value, never a crash after the run or a run
without bound."""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.cli.main import main
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.scenario import load_scenario

SPEC = os.path.abspath("examples/platoon/platoon.pi")
BASE = f"""
[scenario]
spec = "{SPEC}"
duration_s = 10.0
[road]
lanes = 2
[defaults]
car = "prius"
speed_m_s = 25.0
[[vehicles]]
name = "L"
role = "Leader"
s_m = 100.0
[[vehicles]]
name = "F"
role = "Follower"
leader = "L"
s_m = 80.0
"""


def _check(tmp_path: Path, text: str) -> Diagnostics:
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    diags = Diagnostics()
    start = time.monotonic()
    load_scenario(str(p), diags, SourceMap())
    assert time.monotonic() - start < 10          # a huge platoon is refused, not built
    return diags


def _set(table: str, key: str, value: str) -> str:
    """BASE with ``key = value`` in ``table`` (a header, or vehicle F's), in
    place of the key's line if it has one."""
    head = 'name = "F"\n' if table == "vehicle" else f"[{table}]\n"
    text = BASE if head in BASE else BASE + f"\n{head}"
    before, _, after = text.partition(head)
    section, sep, rest = after.partition("\n[")
    pattern = re.compile(rf"^{re.escape(key)} = .*$", re.MULTILINE)
    if pattern.search(section):
        section = pattern.sub(lambda _: f"{key} = {value}", section, count=1)
    else:
        section = f"{key} = {value}\n" + section
    return before + head + section + sep + rest


CASES = [
    ("scenario", "duration_s", ["1e308", "0.0", "-5.0", "nan", "inf", "1e6"]),
    ("scenario", "seed", ["-1", str(2**63)]),
    ("road", "lanes", ["0", "17", str(2**70), "1000000000000"]),
    ("road", "lane_width_m", ["0.0", "11.0", "nan"]),
    ("timing", "plant_dt_s", ["1e-9", "0.5", "-inf"]),
    ("timing", "control_period_s", ["100.0"]),
    ("radio", "range_m", ["0.0", "1e9"]),
    ("radio", "beacon_loss", ["1.5", "-0.1"]),
    ("sensors", "laser_range_m", ["1e5"]),
    ("can", "bitrate", ["1000", "10000000"]),
    ("safety", "floor_m", ["-1.0", "1000.0"]),
    ("defaults", "speed_m_s", ["nan", "inf", "-1.0", "101.0", '"25"']),
    ("vehicle", "speed_m_s", ["nan", "inf", "1e9"]),
    ("vehicle", "s_m", ["nan", "1e300"]),
    ("vehicle", "group", [str(2**70), "4096", "-1"]),
    ("vehicle", "address", ["254", "-1", str(2**40)]),
    ("vehicle", "lane", [str(2**70)]),
    ("vehicle", "params", ["{ d_x = -10.0 }", "{ d_x = 0.0 }", "{ d_x = nan }",
                           "{ d_x = 1e9 }", '{ d_x = "10" }']),
]


@pytest.mark.parametrize("table, key, value",
                         [(t, k, v) for t, k, vs in CASES for v in vs])
def test_a_value_out_of_range_is_one_error_naming_its_key(table: str, key: str, value: str,
                                                          tmp_path: Path) -> None:
    diags = _check(tmp_path, _set(table, key, value))
    errors = [d for d in diags if d.code.startswith("S")]
    assert errors, (key, value)
    assert len(errors) <= 2, [d.message for d in errors]   # the value (and, at most, a consequence)
    first = errors[0]
    assert first.code in ("S0003", "S0017") and key.split(".")[-1] in first.message + \
        " ".join(d.message for d in errors)
    assert "must be" in first.message or "is not on the road" in first.message


@settings(max_examples=100, deadline=None)
@given(st.one_of(st.integers(min_value=17), st.integers(max_value=0)))
def test_lanes_outside_1_to_16(lanes: int) -> None:
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        diags = _check(Path(d), _set("road", "lanes", str(lanes)))
    [e] = [x for x in diags if "road.lanes" in x.message]
    assert "must be between 1 and 16" in e.message


@settings(max_examples=100, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True).filter(
    lambda x: not (0 < x <= 86_400.0 and x / 0.01 <= 1e7)))
def test_durations_outside_the_range(duration: float) -> None:
    import tempfile
    text = BASE.replace("duration_s = 10.0", f"duration_s = {_toml_float(duration)}")
    with tempfile.TemporaryDirectory() as d:
        diags = _check(Path(d), text)
    assert [x.code for x in diags] == ["S0003"], [x.message for x in diags]


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def test_a_string_speed_in_defaults_is_one_error(tmp_path: Path) -> None:
    diags = _check(tmp_path, _set("defaults", "speed_m_s", '"25"').replace(
        "speed_m_s = 25.0\n", "", 1))
    want = "`defaults.speed_m_s` must be a number in m/s, not a string"
    assert [d.message for d in diags] == [want]


def test_an_empty_spec_path_says_so(tmp_path: Path) -> None:
    diags = _check(tmp_path, BASE.replace(f'spec = "{SPEC}"', 'spec = ""'))
    assert any("`scenario.spec` is empty" in d.message for d in diags)


@pytest.mark.parametrize("platoon, message", [
    ("size = 1000000000", "`platoons[0].size` must be between 1 and 254"),
    ("size = 5\njoiners = 50", "50 joiners for 4 followers"),
    ("size = 5\njoiners = 300", "must be between 0 and 253"),
    ("size = 5\njoiners = 10", "10 joiners for 4 followers"),
    ("size = 200\njoiners = 100", "a bus addresses at most 254"),
])
def test_platoons_are_bounded(platoon: str, message: str, tmp_path: Path) -> None:
    text = BASE.split("[[vehicles]]")[0] + f"[[platoons]]\ns_m = 1000.0\n{platoon}\n"
    diags = _check(tmp_path, text)
    assert any(message in d.message for d in diags), [d.message for d in diags]


def test_out_naming_a_file_is_refused_before_the_run(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(BASE, encoding="utf-8")
    out = tmp_path / "out"
    out.write_text("not a folder")
    start = time.monotonic()
    assert main(["simulate", str(scenario), "--out", str(out), "--no-progress"]) == 2
    assert time.monotonic() - start < 5                        # refused before any run
    assert f"--out {out}: is a file, not a folder" in capsys.readouterr().err
    assert out.read_text() == "not a folder"


def test_outputs_appear_whole_or_not_at_all(tmp_path: Path, monkeypatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(BASE.replace("duration_s = 10.0", "duration_s = 1.0"), encoding="utf-8")
    from picc.sim import plots

    def broken(*a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(plots, "write_all", broken)
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out), "--no-progress"]) == 1
    assert "nothing was written there" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == [scenario]
