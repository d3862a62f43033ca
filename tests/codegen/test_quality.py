"""The generated package is lint-clean, type-checks strictly, imports only
picc.runtime and the standard library, and points every state back at its
spec line."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

from codegen_helpers import assert_same_tables

import picc

PICC_ROOT = Path(picc.__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    path = BIN / name
    return str(path) if path.exists() else name


def test_ruff_passes_on_the_generated_package(platoon_dir: Path) -> None:
    run = subprocess.run([_tool("ruff"), "check", "--isolated", "--no-cache", "platoon"],
                         cwd=platoon_dir, capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stdout + run.stderr


def test_mypy_strict_passes_on_the_generated_package(platoon_dir: Path, tmp_path: Path) -> None:
    env = {**os.environ, "MYPYPATH": str(PICC_ROOT)}
    run = subprocess.run([_tool("mypy"), "--strict", "--follow-imports=silent",
                          "--cache-dir", str(tmp_path / "mypy-cache"), "platoon"],
                         cwd=platoon_dir, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stdout + run.stderr


def _imports(tree: ast.Module) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((0, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.append((node.level, node.module or ""))
    return out


def test_generated_code_imports_only_picc_runtime_and_the_standard_library(
        platoon_dir: Path) -> None:
    files = sorted((platoon_dir / "platoon").glob("*.py"))
    assert len(files) >= 8
    for f in files:
        for level, module in _imports(ast.parse(f.read_text(encoding="utf-8"))):
            if level:                     # the package's own modules
                continue
            top = module.split(".")[0]
            ok = module == "picc.runtime" or module.startswith("picc.runtime.") \
                or (top in sys.stdlib_module_names and top != "picc")
            assert ok, f"{f.name} imports {module}"


def test_every_state_carries_a_comment_with_its_spec_line(platoon_dir: Path) -> None:
    spec = (PICC_ROOT / "examples" / "platoon" / "platoon.pi").read_text().splitlines()
    n_states = 0
    for f in sorted((platoon_dir / "platoon").glob("behavior_*.py")):
        for line in f.read_text().splitlines():
            m = re.match(r"\s*State\('[^']*', (\d+), .*\),  # \[\d+\] line (\d+): (.+)$", line)
            if line.strip().startswith("State("):
                assert m, f"{f.name}: state without its comment: {line}"
                assert m.group(1) == m.group(2)
                assert 1 <= int(m.group(2)) <= len(spec)
                n_states += 1
    assert n_states == 2 + 29 + 29


def test_every_definition_is_introduced_by_its_spec_line(platoon_dir: Path) -> None:
    text = (platoon_dir / "platoon" / "behavior_follower.py").read_text()
    assert "    # line 20: Ident(y)         = get_id(id) . 'y<id> . y(flag) . Respond(y, flag)\n" \
        in text
    assert "# [17] line 20: y(flag)" in text


def test_guards_are_python_functions_of_the_guard_tree(platoon_dir: Path) -> None:
    text = (platoon_dir / "platoon" / "automaton_follower_ha.py").read_text()
    assert ("def guard_make_space_0(obs: Observations, p: Mapping[str, float], "
            "v: Mapping[str, object]) -> bool:\n"
            "    return abs(obs.observe('dist_x', v['L']) - p['d_x']) < p['eps_x']\n") in text


def test_generated_tables_equal_the_lowered_tables(platoon, monkeypatch) -> None:
    """The generated modules rebuild exactly the tables picc.lower made."""
    from picc.driver import compile_file

    monkeypatch.chdir(PICC_ROOT)
    table = compile_file("examples/platoon/platoon.pi").table
    assert table is not None
    assert_same_tables(platoon.PROGRAM, table)
