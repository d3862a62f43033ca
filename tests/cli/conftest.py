"""Fixtures for the command-line tests: picc run as a real subprocess, with a
private compile cache, and one short run of the homogeneous experiment."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def picc_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    env = dict(os.environ)
    env["PICC_CACHE_DIR"] = str(tmp_path_factory.mktemp("picc-cache"))
    env["PYTHONPATH"] = str(ROOT)
    return env


def picc(args: list[str], env: dict[str, str], cwd: Path = ROOT,
         timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``python -m picc ARGS`` to completion, output captured."""
    return subprocess.run([sys.executable, "-m", "picc", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


@pytest.fixture(scope="session")
def homogeneous_run(picc_env: dict[str, str],
                    tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The homogeneous experiment's folder (30 s simulated, the first two joins) and the
    compiled example in ``platoon/`` beside it."""
    out = tmp_path_factory.mktemp("homogeneous")
    run = picc(["simulate", str(ROOT / "examples/platoon/homogeneous.toml"), "--out", str(out),
                "--duration", "30", "--no-progress"], picc_env)
    assert run.returncode == 0, run.stderr
    comp = picc(["compile", str(ROOT / "examples/platoon/platoon.pi"), "-o", str(out)],
                picc_env)
    assert comp.returncode == 0, comp.stderr
    yield out
