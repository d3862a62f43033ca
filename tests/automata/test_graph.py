"""picc graph: DOT for the example's automata and behaviors, rendered by dot."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from picc.cli.main import main
from picc.driver import check_file
from picc.graph import graphs

from .helpers import EXAMPLE

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")


def _graphs() -> dict[str, str]:
    result = check_file(str(EXAMPLE))
    assert result.program is not None
    return graphs(result.program)


def test_one_graph_per_automaton_and_behavior() -> None:
    assert sorted(_graphs()) == [
        "Follower.behavior.dot", "FollowerHA.automaton.dot", "Joiner.behavior.dot",
        "JoinerHA.automaton.dot", "Leader.behavior.dot", "LeaderHA.automaton.dot"]


def test_dot_is_deterministic() -> None:
    assert _graphs() == _graphs()


def test_automaton_reads_like_the_papers_figure() -> None:
    dot = _graphs()["FollowerHA.automaton.dot"]
    assert '[label="MakeSpace\\n\\nẋ = f_x(L)\\nẏ = f_y(L\')"]' in dot
    assert 'init -> m0 [label="L := ldr"]' in dot                    # initial arrow
    assert 'm0 -> m1 [label="align_start / L\' := L, L := ldr"]' in dot
    assert 'm1 -> m2 [label="[|dist_x(L) - d_x| < eps_x] / align_done"]' in dot
    assert 'm2 -> m0 [label="merge_done"]' in dot


def test_become_is_a_rectangle_named_after_the_role() -> None:
    dot = _graphs()["JoinerHA.automaton.dot"]
    assert 'b0 [shape=box, label="Follower\\n(becomes FollowerHA)"]' in dot
    assert 'm3 -> b0 [label="[|dist_y(L) - d_y| < eps_y] / merge_done"]' in dot


def test_behavior_graph_has_definitions_calls_and_names() -> None:
    dot = _graphs()["Joiner.behavior.dot"]
    assert 'label="Joiner", peripheries=2' in dot                      # entry point
    assert 'label="Merge(y)\\nsends on y"' in dot
    assert '(another behavior: role change to FollowerHA)' in dot
    assert 'label="merge_done\\nsignal"' in dot and 'label="b\\nbroadcast"' in dot


@needs_dot
@pytest.mark.parametrize("name", sorted(_graphs()))
def test_dot_renders(name: str, tmp_path: Path) -> None:
    src = tmp_path / name
    src.write_text(_graphs()[name], encoding="utf-8")
    out = tmp_path / (name + ".png")
    proc = subprocess.run(["dot", "-Tpng", "-o", str(out), str(src)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@needs_dot
def test_cli_writes_and_renders_svg(tmp_path: Path, capsys) -> None:
    assert main(["graph", str(EXAMPLE), "-o", str(tmp_path / "g"), "--svg"]) == 0
    files = sorted(p.name for p in (tmp_path / "g").iterdir())
    assert "JoinerHA.automaton.dot" in files and "JoinerHA.automaton.svg" in files
    assert len(files) == 12
    assert "<svg" in (tmp_path / "g" / "FollowerHA.automaton.svg").read_text()


def test_cli_default_directory(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["graph", str(EXAMPLE)]) == 0
    assert (tmp_path / "platoon-graphs" / "LeaderHA.automaton.dot").is_file()


def test_cli_without_graphviz_says_how_to_install(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr("picc.cli.graph.shutil.which", lambda name: None)
    assert main(["graph", str(EXAMPLE), "-o", str(tmp_path), "--png"]) == 1
    err = capsys.readouterr().err
    assert "apt-get install graphviz" in err and "Traceback" not in err
    assert (tmp_path / "FollowerHA.automaton.dot").is_file()       # the DOT is still written


def test_cli_refuses_a_spec_with_errors(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.pi"
    bad.write_text(EXAMPLE.read_text().replace("-> MakeSpace", "-> Nowhere"), encoding="utf-8")
    assert main(["graph", str(bad), "-o", str(tmp_path / "g")]) == 1
    assert "E0205" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
