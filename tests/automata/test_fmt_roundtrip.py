"""``picc fmt`` on automata, interfaces and roles: printing then parsing gives
the same AST (spans aside), and printing is canonical (idempotent)."""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings

from picc.diagnostics import Diagnostics, Span
from picc.fmt import format_spec
from picc.syntax import ast
from picc.syntax.parser import parse

from .helpers import CORPUS, EXAMPLE, ROOT
from .strategies import spec as random_spec

FILES = [EXAMPLE, ROOT / "picc" / "prelude" / "vehicle.pi", *sorted(CORPUS.glob("*.pi"))]


def strip(node: Any) -> Any:
    """The AST as nested tuples without spans or paths."""
    if isinstance(node, Span):
        return None
    if is_dataclass(node) and not isinstance(node, type):
        return (type(node).__name__, *(strip(getattr(node, f.name)) for f in fields(node)
                                       if f.name not in ("span", "path")))
    if isinstance(node, (tuple, list)):
        return tuple(strip(x) for x in node)
    return node


def _parse(text: str) -> ast.Spec:
    diags = Diagnostics()
    spec = parse(text, "<t>", diags)
    assert not diags.has_errors, [(d.code, d.span.line, d.span.column, d.message) for d in diags]
    return spec


def _round_trip(text: str) -> str:
    spec = _parse(text)
    printed = format_spec(spec)
    again = _parse(printed)
    assert strip(again) == strip(spec)
    assert format_spec(again) == printed
    return printed


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_files_round_trip(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    _round_trip(text)
    assert _parse(text).automata or _parse(text).interfaces or _parse(text).roles or \
        path.name.startswith("good_no")


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_spec)
def test_random_automata_round_trip(text: str) -> None:
    _round_trip(text)


def test_canonical_form_of_the_follower_automaton() -> None:
    text = EXAMPLE.read_text(encoding="utf-8")
    printed = _round_trip(text)
    assert ("automaton FollowerHA {\n"
            "    param d_x: m = 10.0\n"
            "    param eps_x: m = 0.5\n"
            "    var L, L'\n"
            "    initial Follow / L := ldr\n"
            "    mode Follow {\n"
            "        x' = f_x(L)\n"
            "        y' = f_y(L)\n"
            "        on align_start / L' := L, L := ldr -> MakeSpace\n"
            "    }\n"
            "    mode MakeSpace {\n"
            "        x' = f_x(L)\n"
            "        y' = f_y(L')\n"
            "        when |dist_x(L) - d_x| < eps_x / align_done -> MergeStart\n"
            "    }\n") in printed
    assert "        when |dist_y(L) - d_y| < eps_y / merge_done -> become FollowerHA\n" in printed
    assert "role Leader : LeaderHA\nrole Follower : FollowerHA\nrole Joiner : JoinerHA\n" in printed


def test_messy_automaton_prints_canonically() -> None:
    messy = ("automaton A{param k=2 var L initial M/L:=ldr mode M{y'=g_y x'=f_x(L) "
             "on align_start when not(dist_x(L)<1)and(speed>k*(1+2)or speed<0)/L:=ldr,"
             "align_done->become B priority 3}}\nrole X:A")
    printed = _round_trip(messy)
    assert printed == (
        "automaton A {\n"
        "    param k = 2\n"
        "    var L\n"
        "    initial M / L := ldr\n"
        "    mode M {\n"
        "        y' = g_y\n"
        "        x' = f_x(L)\n"
        "        on align_start when not dist_x(L) < 1 and (speed > k * (1 + 2) or speed < 0)"
        " / L := ldr, align_done -> become B priority 3\n"
        "    }\n"
        "}\n"
        "\n"
        "role X : A\n")
