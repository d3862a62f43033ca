"""Every subcommand of picc has a description and every option a help text:
walks the whole argparse tree (sub-subcommands such as ``picc can decode``
included), so a new option without help fails here."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from picc.cli.main import SUBCOMMANDS, build_parser


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, path + (name,))


ALL = list(_commands(build_parser()))


def test_the_walk_reaches_every_subcommand_and_the_nested_ones() -> None:
    tops = {p[0] for p, _ in ALL if len(p) == 1}
    assert tops == set(SUBCOMMANDS)
    assert ("can", "decode") in {p for p, _ in ALL} and ("can", "msc") in {p for p, _ in ALL}


@pytest.mark.parametrize("path,parser", ALL[1:], ids=[" ".join(p) for p, _ in ALL[1:]])
def test_every_subcommand_has_a_description_and_every_option_help(
        path: tuple[str, ...], parser: argparse.ArgumentParser) -> None:
    assert parser.description and len(parser.description.split()) >= 4, \
        f"picc {' '.join(path)} has no description"
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help.strip() and action.help != argparse.SUPPRESS, \
            f"picc {' '.join(path)}: {name} has no help text"


def test_the_top_level_lists_each_subcommand_with_a_line() -> None:
    out = subprocess.run([sys.executable, "-m", "picc", "--help"], check=False,
                         capture_output=True, text=True, timeout=60).stdout
    for name in SUBCOMMANDS:
        line = next((x for x in out.splitlines() if x.strip().startswith(name + " ")), None)
        assert line is not None and len(line.split()) > 2, (name, out)
