"""Scenario errors: each S-code names the file, the key (line:col) and the reason."""

from __future__ import annotations

import os
import textwrap

import pytest

from picc.diagnostics import Diagnostics, SourceMap, render
from picc.sim.prepare import prepare

SPEC = os.path.abspath("examples/platoon/platoon.pi")

GOOD = f'''\
[scenario]
spec = "{SPEC}"
duration_s = 5.0

[[vehicles]]
name = "L"
car = "prius"
role = "Leader"
lane = 0
s_m = 100.0
speed_m_s = 25.0

[[vehicles]]
name = "F"
car = "prius"
role = "Follower"
leader = "L"
lane = 0
s_m = 85.0
speed_m_s = 25.0
'''


def _check(tmp_path, text: str) -> list:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    diags = Diagnostics()
    sources = SourceMap()
    out = prepare(str(path), diags, sources)
    errors = diags.errors()
    if errors:
        assert out is None
    for d in errors:
        rendered = render(d, sources)
        assert rendered.startswith(f"{d.span.path}:{d.span.line}:{d.span.column}: error[{d.code}]")
        if d.code.startswith("S"):
            assert d.span.path == str(path)
            assert "^" in rendered               # the source line and a caret
    return errors


def _only(errors, code):
    assert [d.code for d in errors] == [code], [(d.code, d.message) for d in errors]
    return errors[0]


def test_good_scenario_has_no_errors(tmp_path) -> None:
    assert _check(tmp_path, GOOD) == []


def test_toml_syntax_error_S0001(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace('car = "prius"\nrole = "Leader"',
                                            'car = "prius\nrole = "Leader"')), "S0001")
    assert d.span.line == 7 and "not valid TOML" in d.message


def test_missing_key_S0002(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace("duration_s = 5.0\n", "")), "S0002")
    assert "scenario.duration_s" in d.message and d.span.line == 1


@pytest.mark.parametrize("key", ["car", "speed_m_s"])
def test_a_vehicle_without_car_or_speed_and_no_default_S0002(tmp_path, key: str) -> None:
    """Each vehicle needs both unless [defaults] gives them (a vehicle without a
    car was dropped, and the scenario reported as having no vehicles)."""
    text = GOOD.replace('car = "prius"\n', "") if key == "car" else \
        GOOD.replace("speed_m_s = 25.0\n", "")
    errors = _check(tmp_path, text)
    assert [d.code for d in errors] == ["S0002", "S0002"]
    assert [f"vehicles[{k}].{key}" in d.message for k, d in enumerate(errors)] == [True, True]
    assert [d.span.line for d in errors] == [5, 12]              # each vehicle's table
    assert "no vehicles" not in " ".join(d.message for d in errors)
    given = "car = \"x5\"" if key == "car" else "speed_m_s = 20.0"
    assert _check(tmp_path, text.replace("\n[[vehicles]]", f"\n[defaults]\n{given}\n\n[[vehicles]]",
                                         1)) == []


def test_bad_type_and_unit_S0003(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace("s_m = 85.0", 's_m = "85 m"')), "S0003")
    assert (d.span.line, d.span.column) == (19, 1)
    assert "vehicles[1].s_m" in d.message and "number in m" in d.message
    d = _only(_check(tmp_path, GOOD.replace("duration_s = 5.0", "duration_s = -5.0")), "S0003")
    assert "must be > 0" in d.message and d.span.line == 3


def test_unknown_key_S0004(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace("lane = 0\ns_m = 85.0", "lane = 0\nspeed = 3\ns_m = 85.0")),
              "S0004")
    assert "vehicles[1].speed" in d.message and d.span.line == 19


def test_missing_spec_S0005(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace(SPEC, "nowhere.pi")), "S0005")
    assert d.span.line == 2 and "nowhere.pi" in d.message


def test_unknown_car_S0010(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace('car = "prius"\nrole = "Follower"',
                                            'car = "trabant"\nrole = "Follower"')), "S0010")
    assert "trabant" in d.message and (d.span.line, d.span.column) == (15, 1)


def test_unknown_law_S0011(tmp_path) -> None:
    text = GOOD.replace('leader = "L"', 'leader = "L"\nlaws = { f_x = "fuzzy" }')
    d = _only(_check(tmp_path, text), "S0011")
    assert "unknown law `fuzzy`" in d.message and "pid" in d.message
    assert d.span.line == 18 and d.span.column == 10
    text = GOOD.replace('leader = "L"', 'leader = "L"\nlaws = { f_x = "lane" }')
    d = _only(_check(tmp_path, text), "S0011")
    assert "cannot drive f_x" in d.message


def test_role_the_spec_does_not_define_S0013(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace('role = "Follower"', 'role = "Captain"')), "S0013")
    assert "Captain" in d.message and "Leader, Follower, Joiner" in d.message
    assert d.span.line == 16


def test_vehicles_overlapping_at_start_S0014(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace("s_m = 85.0", "s_m = 97.0")), "S0014")
    assert "`F` overlaps `L`" in d.message and d.span.line == 19


def test_unknown_leader_S0015(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace('leader = "L"', 'leader = "Q"')), "S0015")
    assert "`Q`" in d.message and d.span.line == 17


def test_unknown_parameter_S0016(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace('leader = "L"', 'leader = "L"\nparams = { d_z = 3.0 }')),
              "S0016")
    assert "d_z" in d.message and "d_x" in d.message and d.span.line == 18


def test_lane_off_the_road_S0017(tmp_path) -> None:
    d = _only(_check(tmp_path, GOOD.replace("lane = 0\ns_m = 85.0", "lane = 4\ns_m = 85.0")), "S0017")
    assert "lane 4" in d.message and d.span.line == 18


def test_unknown_speed_profile_S0019(tmp_path) -> None:
    text = GOOD.replace('s_m = 100.0', 's_m = 100.0\nspeed_profile = { kind = "zigzag" }')
    d = _only(_check(tmp_path, text), "S0019")
    assert "zigzag" in d.message and d.span.line == 11


def test_spec_with_errors_S0006(tmp_path) -> None:
    bad = tmp_path / "bad.pi"
    bad.write_text("behavior Leader {\n    Leader = 'drive . Nowhere\n}\n", encoding="utf-8")
    errors = _check(tmp_path, GOOD.replace(SPEC, str(bad)))
    codes = [d.code for d in errors]
    assert "S0006" in codes and any(c.startswith("E") for c in codes)


@pytest.mark.parametrize("snippet, code", [
    ("[timing]\ncontrol_period_s = 0.015\n", "S0003"),
    ("[timing]\ncontrol_period_s = 0.07\n", "S0003"),      # not a multiple of law_period_s
    ("[can]\nfaults = [{ kind = \"gremlins\", probability = 0.1 }]\n", "S0003"),
    ("[radio]\nbeacon_loss = 1.5\n", "S0003"),
])
def test_more_bad_values(tmp_path, snippet: str, code: str) -> None:
    errors = _check(tmp_path, GOOD + "\n" + textwrap.dedent(snippet))
    assert [d.code for d in errors] == [code]
