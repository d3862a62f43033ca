"""Dependencies are declared as used, and a generated controller runs on an
install of picc alone: picc.runtime and the generated package import nothing
but the standard library."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from picc.cli.main import EXTRA_OF

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

# import name -> the distribution that provides it
DIST_OF = {"can": "python-can", "lark": "lark", "jinja2": "jinja2", "cantools": "cantools",
           "numpy": "numpy", "scipy": "scipy", "matplotlib": "matplotlib",
           "numba": "numba", "tqdm": "tqdm", "dask": "dask", "distributed": "dask",
           "pyarrow": "pyarrow", "rtamt": "rtamt", "tomli_w": "tomli-w", "libsumo": "libsumo",
           "sumo": "eclipse-sumo", "hypothesis": "hypothesis"}


def _imports(folder: Path) -> set[str]:
    """Top-level names of every module imported anywhere under ``folder``."""
    found = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found


def _third_party(names: set[str]) -> set[str]:
    return {n for n in names if n not in sys.stdlib_module_names and n != "picc"}


def _requirements(extra: str, seen: frozenset[str] = frozenset()) -> set[str]:
    """The distributions an extra brings, following ``picc[...]`` references."""
    out = set()
    for req in PROJECT["optional-dependencies"][extra]:
        m = re.match(r"picc\[([\w,]+)\]", req)
        if m:
            for inner in m.group(1).split(","):
                if inner not in seen:
                    out |= _requirements(inner, seen | {extra})
        else:
            out.add(re.split(r"[<>=\[ ;]", req, maxsplit=1)[0].lower())
    return out


def test_every_third_party_import_is_declared() -> None:
    used = _third_party(_imports(ROOT / "picc"))
    assert used, "the scan found nothing"
    unknown = used - set(DIST_OF)
    assert not unknown, f"imported but not mapped to a distribution here: {unknown}"
    declared = set().union(*(_requirements(e) for e in PROJECT["optional-dependencies"]))
    missing = {DIST_OF[n] for n in used} - declared
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def test_the_command_line_names_the_extra_of_every_import() -> None:
    for name in _third_party(_imports(ROOT / "picc")):
        extra = EXTRA_OF[name]
        assert DIST_OF[name] in _requirements(extra), (name, extra)


def test_dev_pulls_every_extra() -> None:
    dev = _requirements("dev")
    for extra in PROJECT["optional-dependencies"]:
        if extra not in ("dev", "sumo"):         # SUMO stays optional: its wheels are large
            assert _requirements(extra) <= dev, extra


def test_the_runtime_needs_nothing_but_the_standard_library() -> None:
    assert PROJECT["dependencies"] == []
    assert not _third_party(_imports(ROOT / "picc" / "runtime"))


def test_a_generated_controller_runs_without_any_third_party_package() -> None:
    """``python -S`` sees no site-packages at all: only the repository's picc and the
    golden generated package, as on a controller installed with picc alone."""
    script = (
        "import sys\n"
        "from picc.runtime import MemoryTransport, StaticObservations, Vid\n"
        "from platoon import VehicleController\n"
        "bus = MemoryTransport()\n"
        "cars = [VehicleController(1, 'Leader', bus.endpoint(1)),\n"
        "        VehicleController(2, 'Follower', bus.endpoint(2), leader=Vid(1))]\n"
        "road = StaticObservations({'dist_x': 10.0, 'dist_y': 0.0, 'speed': 20.0})\n"
        "for k in range(3):\n"
        "    for car in cars:\n"
        "        out = car.step(0.1 * k, road)\n"
        "print(out.role, out.mode)\n"
        "third = sorted(m for m in sys.modules if m.split('.')[0] not in sys.stdlib_module_names\n"
        "               and m.split('.')[0] not in ('picc', 'platoon', '__main__'))\n"
        "print(third)\n")
    env = {"PYTHONPATH": f"{ROOT}:{ROOT / 'tests' / 'golden'}", "PATH": "/usr/bin:/bin"}
    run = subprocess.run([sys.executable, "-S", "-c", script], env=env, capture_output=True,
                         text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["Follower Follow", "[]"]


def test_a_command_without_its_extra_says_what_to_install() -> None:
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    run = subprocess.run([sys.executable, "-S", "-m", "picc", "check",
                          str(ROOT / "examples/platoon/platoon.pi")], env=env,
                         capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert "pip install 'picc[compiler]'" in run.stderr
