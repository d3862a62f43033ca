"""A spec with timeouts, delays, an output branch and a timed replication
compiles to a package that is lint-clean, type-checks strictly, builds the
lowered tables and behaves as the runtime's tests say (tests/runtime/test_timeouts.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from codegen_helpers import assert_same_tables, compile_to, import_package

import picc
from picc.runtime import MemoryTransport, StaticObservations

SPEC = Path(__file__).resolve().parents[1] / "runtime" / "specs" / "timed.pi"
BIN = Path(sys.executable).parent
PICC_ROOT = Path(picc.__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def timed_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("timed_out")
    compile_to(SPEC, out)
    return out


def test_generated_timed_package_is_clean(timed_dir: Path, tmp_path: Path) -> None:
    ruff = subprocess.run([str(BIN / "ruff"), "check", "--isolated", "--no-cache", "timed"],
                          cwd=timed_dir, capture_output=True, text=True, timeout=120, check=False)
    assert ruff.returncode == 0, ruff.stdout + ruff.stderr
    env = {**os.environ, "MYPYPATH": str(PICC_ROOT)}
    mypy = subprocess.run([str(BIN / "mypy"), "--strict", "--follow-imports=silent",
                           "--cache-dir", str(tmp_path / "mypy-cache"), "timed"],
                          cwd=timed_dir, env=env, capture_output=True, text=True, timeout=300,
                          check=False)
    assert mypy.returncode == 0, mypy.stdout + mypy.stderr
    text = (timed_dir / "timed" / "behavior_giver.py").read_text(encoding="utf-8")
    assert "After(seconds=1.5" in text and "after(1.5)" in text     # the op and its comment


def test_generated_timed_controllers_give_up_as_the_runtime_does(timed_dir: Path) -> None:
    from picc.driver import check_file
    from picc.lower import lower

    pkg = import_package(timed_dir, "timed")
    checked = check_file(str(SPEC))
    assert_same_tables(pkg.PROGRAM, lower(checked.program, checked.diags))
    obs = StaticObservations(default=0.0)
    for receiver, expected in (("Eager", [(0.3, 2, "drive"), (0.4, 1, "drive")]),
                               ("Late", [(1.7, 1, "keep_dist")]),
                               ("Racing", [(1.7, 1, "keep_dist"), (1.7, 2, "drive")])):
        bus = MemoryTransport()
        cars = [pkg.VehicleController(1, "Giver", bus.endpoint(1)),
                pkg.VehicleController(2, receiver, bus.endpoint(2))]
        seen = []
        for k in range(50):
            for car in cars:
                out = car.step(k * 0.1, obs)
                seen += [(round(k * 0.1, 6), car.address, n) for n, _ in out.commands]
        assert seen == expected, receiver
