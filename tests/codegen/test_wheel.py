"""The code generator's templates ship inside the wheel (``picc/_templates``),
so an installed, non-editable picc finds them.

Builds a wheel of a copy of the source tree with ``pip wheel`` (a few
seconds; needs the build backend from the package index, so it is skipped
when no package index is reachable).  Installing that wheel into a fresh venv and
compiling the example with it was done by hand once (see docs/compile.md).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from picc.codegen.env import TEMPLATE_NAMES

ROOT = Path(__file__).resolve().parents[2]


def test_templates_are_inside_the_wheel(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "picc", src / "picc", symlinks=True, ignore=ignore)
    shutil.copytree(ROOT / "templates", src / "templates", ignore=ignore)
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                          "-w", str(tmp_path / "whl"), str(src)],
                         capture_output=True, text=True, timeout=300, check=False)
    if run.returncode != 0:
        offline = ("No matching distribution", "Could not find a version", "connection",
                   "Network is unreachable")
        if any(s in run.stderr for s in offline):
            pytest.skip(f"no package index for the build backend: {run.stderr[-300:]}")
        pytest.fail(run.stderr)
    wheel = next((tmp_path / "whl").glob("picc-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for template in TEMPLATE_NAMES:
        assert f"picc/_templates/{template}" in names
        shipped = zipfile.ZipFile(wheel).read(f"picc/_templates/{template}")
        assert shipped == (ROOT / "templates" / template).read_bytes()
