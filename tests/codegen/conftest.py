"""Fixtures for the code generator's tests (helpers in codegen_helpers.py)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest
from codegen_helpers import EXAMPLE_REL, ROOT, ScriptedRoad, compile_to, import_package


@pytest.fixture(scope="session")
def platoon_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The example compiled (from the repository root, as the golden record is)."""
    out = tmp_path_factory.mktemp("platoon_out")
    import os

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        compile_to(EXAMPLE_REL, out)
    finally:
        os.chdir(cwd)
    return out


@pytest.fixture(scope="session")
def platoon(platoon_dir: Path) -> Iterator[ModuleType]:
    """The generated example package, imported."""
    module = import_package(platoon_dir, "platoon")
    yield module


@pytest.fixture
def compile_spec(tmp_path: Path) -> Callable[..., tuple[Path, dict[str, str]]]:
    """Write spec text to a file, compile it; (output folder, files)."""
    counter = [0]

    def run(text: str, *, package: str | None = None, stem: str = "spec") -> tuple[Path, dict[str, str]]:
        counter[0] += 1
        spec = tmp_path / f"{stem}.pi"
        spec.write_text(text, encoding="utf-8")
        out = tmp_path / f"out{counter[0]}"
        files = compile_to(spec, out, package=package)
        return out, files

    return run


@pytest.fixture
def road(platoon: ModuleType) -> Callable[..., ScriptedRoad]:
    def make(roles: dict[int, tuple[str, int | None]], choice: dict[int, int],
             cue: int = 2) -> ScriptedRoad:
        return ScriptedRoad(platoon, roles, choice, cue)

    return make

