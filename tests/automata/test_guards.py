"""Interval reasoning on guards and the unit algebra, case by case."""

from __future__ import annotations

import pytest

from picc.check.guards import GuardReader, guard_text
from picc.check.units import Dim, parse_unit
from picc.diagnostics import Diagnostics
from picc.syntax import ast
from picc.syntax.parser import parse

PARAMS = {"d_x": 10.0, "eps_x": 0.5, "k": 2.0}


def _guard(text: str) -> ast.Guard:
    spec = f"""automaton A {{
    initial M
    mode M {{
        x' = g_x
        y' = g_y
        when {text} -> M
    }}
}}"""
    diags = Diagnostics()
    g = parse(spec, "g.pi", diags).automata[0].modes[0].transitions[0].guard
    assert not list(diags) and g is not None
    return g


@pytest.mark.parametrize("text", [
    "1 < 0",
    "|dist_x(L)| < 0",
    "0 > |dist_x(L) - d_x|",
    "dist_x(L) < 0 and dist_x(L) > eps_x",
    "|dist_x(L) - d_x| < eps_x and dist_x(L) > 11",
    "not (dist_x(L) >= 0) and dist_x(L) > 1",
    "2 * dist_x(L) > 4 and dist_x(L) - 1 < 0",
    "-dist_x(L) > 0 and dist_x(L) > 0",
    "(1 < 0 or d_x < 0) and speed > 0",
    "dist_x(L) == 1 and dist_x(L) == 2",
    "|1 - d_x| < 9",
])
def test_never(text: str) -> None:
    assert GuardReader(PARAMS).never(_guard(text)), text


@pytest.mark.parametrize("text", [
    "|dist_x(L) - d_x| < eps_x",
    "dist_x(L) < 0 or dist_x(L) > 1",
    "dist_x(L) * speed < 0",                 # a product of observables: not read
    "dist_x(L) < speed and dist_x(L) > 1",   # two atoms: not read
    "dist_x(L) <= 0 and dist_x(L) >= 0",
    "not (dist_x(L) == 1)",
])
def test_may_hold(text: str) -> None:
    assert not GuardReader(PARAMS).never(_guard(text)), text


def test_always_and_exclusive() -> None:
    r = GuardReader(PARAMS)
    assert r.always(_guard("|dist_x(L)| >= 0"))
    assert r.always(_guard("0 < 1 or speed > 3"))
    assert not r.always(_guard("speed > 3"))
    assert r.exclusive(_guard("|dist_x(L) - d_x| < eps_x"), _guard("|dist_x(L) - d_x| >= eps_x"))
    assert r.exclusive(_guard("dist_x(L) < d_x"), _guard("dist_x(L) > k * d_x"))
    assert r.exclusive(_guard("|dist_x(L) - d_x| < eps_x"), _guard("dist_x(L) > 11"))
    assert not r.exclusive(_guard("dist_x(L) < d_x"), _guard("dist_x(L) < 2 * d_x"))
    assert not r.exclusive(_guard("dist_x(L) < d_x"), _guard("dist_y(L) < d_x"))


def test_guard_text_round_trips_precedence() -> None:
    for text in ["|dist_x(L) - d_x| < eps_x", "a - (b - c) < 1", "(a + b) * c > 1",
                 "x < 1 and (y < 2 or z < 3)", "not (x < 1)", "-x < -1"]:
        assert guard_text(_guard(text)) == text


def test_units() -> None:
    assert parse_unit("m") == Dim((("m", 1),))
    assert parse_unit("m/s^2") == Dim((("m", 1), ("s", -2)))
    assert str(parse_unit("m/s")) == "m/s"
    assert parse_unit("m/s") * parse_unit("s") == parse_unit("m")
    assert parse_unit("meters") is None and parse_unit("m/h") is None
