"""The notation for a spec's own properties, and the instance notation."""

from __future__ import annotations

import pytest

from picc.verify.instance import InstanceError, load_scenario, parse_instance
from picc.verify.properties import PropertyError, parse_properties

from .helpers import PLATOON, verdicts, verify

ROLES = ("Leader", "Follower", "Follower", "Joiner")


def test_instance_string() -> None:
    inst = parse_instance("Leader, Follower x2, Joiner@2 x2")
    assert [(v.addr, v.role, v.leader, v.join) for v in inst.vehicles] == [
        (1, "Leader", None, None), (2, "Follower", 1, None), (3, "Follower", 1, None),
        (4, "Joiner", None, 2), (5, "Joiner", None, 2)]


@pytest.mark.parametrize("text,needle", [
    ("", "empty"), ("Leader,, Joiner", "item 2"), ("leader", "upper-case"),
    ("Leader, Joiner@9", "join target 9"), ("Leader x0", "count"),
])
def test_bad_instances_say_why(text: str, needle: str) -> None:
    with pytest.raises(InstanceError, match=needle):
        parse_instance(text)


def test_scenario_instance(tmp_path: object) -> None:
    import pathlib
    p = pathlib.Path(str(tmp_path)) / "s.toml"
    p.write_text('[[vehicle]]\nrole = "Leader"\n[[vehicle]]\nrole = "Follower"\n'
                 '[[vehicle]]\nrole = "Joiner"\njoin = 2\n')
    inst = load_scenario(str(p))
    assert [(v.role, v.leader, v.join) for v in inst.vehicles] == [
        ("Leader", None, None), ("Follower", 1, None), ("Joiner", None, 2)]
    p.write_text("[[vehicle]]\nrole = 3\n")
    with pytest.raises(InstanceError, match="no `role`"):
        load_scenario(str(p))


def test_property_notation_evaluates_on_states() -> None:
    props = parse_properties(
        "# comment\n"
        "property one_leader: always count(role == Leader) <= 1\n"
        "property joined: eventually all Joiner become Follower\n"
        "property no_lost: never count(role == Follower and ldr == none) > 0\n",
        "p.props", ROLES)
    assert [(p.name, p.kind, p.line) for p in props] == [
        ("one_leader", "invariant", 2), ("joined", "eventually", 3), ("no_lost", "invariant", 4)]
    leader = ("Leader", None, None, (), None, (), (), (), (), None, 0)
    follower = ("Follower", None, None, (), object(), (), (), (), (), None, 0)
    state = (leader, follower, follower, ("Joiner",) + leader[1:])
    assert props[0].pred(state) and not props[1].pred(state) and props[2].pred(state)
    two = (leader, leader, follower, follower)
    assert not props[0].pred(two)


@pytest.mark.parametrize("text,needle", [
    ("property x always 1 < 2", "expected `property NAME"),
    ("property x: always count(colour == red) > 1", "expected role, initial"),
    ("property x: always count(role == Leader) ~ 1", "unexpected"),
    ("property x: always count(role == Leader)", "ends early"),
    ("property x: always 1 < 2 2", "unexpected `2`"),
])
def test_bad_properties_say_where(text: str, needle: str) -> None:
    with pytest.raises(PropertyError, match=needle) as e:
        parse_properties(text, "p.props", ROLES)
    assert str(e.value).startswith("p.props:1")


def test_user_properties_are_checked(tmp_path: object) -> None:
    import pathlib
    p = pathlib.Path(str(tmp_path)) / "platoon.props"
    p.write_text("property one_leader: always count(role == Leader) == 1\n"
                 "property joiner_stays: always count(initial == Joiner and role == Joiner) == 1\n"
                 "property merged: eventually count(role == Follower) == 3\n")
    report = verify(PLATOON, "Leader, Follower x2, Joiner", props=str(p),
                    only=["one_leader", "joiner_stays", "merged"])
    assert verdicts(report) == {"one_leader": True, "joiner_stays": False, "merged": True}
    v = next(v for v in report.verdicts if v.name == "joiner_stays")
    assert v.steps[-1].kind == "role"          # the step where the joiner becomes a follower
