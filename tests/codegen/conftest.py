"""Fixtures for the code generator's tests: compiling specs to packages on
disk, importing them, and running generated controllers over the in-memory
transport with a scripted low-level layer."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest

from picc.cli.compile import write_package
from picc.driver import compile_file

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "platoon" / "platoon.pi"
EXAMPLE_REL = "examples/platoon/platoon.pi"


def compile_to(spec: str | Path, out: Path, *, package: str | None = None,
               templates: str | None = None) -> dict[str, str]:
    """Compile ``spec`` and write the package under ``out``; the generated files."""
    result = compile_file(str(spec), package=package, templates=templates)
    assert result.ok, [f"{d.span}: {d.code} {d.message}" for d in result.checked.diags]
    write_package(out, result.files)
    return result.files


def import_package(folder: Path, package: str) -> ModuleType:
    """Import the package ``folder/package`` afresh (dropping any earlier import)."""
    for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
        del sys.modules[name]
    sys.path.insert(0, str(folder))
    try:
        importlib.invalidate_caches()
        return importlib.import_module(package)
    finally:
        sys.path.remove(str(folder))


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


# ----------------------------------------------------------------- scenarios
class ScriptedRoad:
    """A scripted low-level layer for a platoon run.

    Each vehicle sees ``StaticObservations`` that start far from every guard
    (``dist_x`` = 50 m, ``dist_y`` = 3.5 m); ``cue`` periods after a vehicle
    enters a mode whose guard waits for the road (``MakeSpace``,
    ``InitiateJoin``, ``Merge``), the observation that guard reads is set to
    the parameter's value — the gap opened, the lane reached.  ``join_ok``
    requests are answered ``True`` only for the follower each joiner chose.
    """

    WAITING = {"MakeSpace": ("dist_x", "d_x"), "InitiateJoin": ("dist_x", "d_x"),
               "Merge": ("dist_y", "d_y")}

    def __init__(self, package: ModuleType, roles: dict[int, tuple[str, int | None]],
                 choice: dict[int, int], cue: int = 2) -> None:
        from picc.runtime import MemoryTransport, StaticObservations, Vid

        self.transport = MemoryTransport()
        self.vehicles = {}
        self.obs = {}
        for addr, (role, leader) in sorted(roles.items()):
            self.vehicles[addr] = package.VehicleController(
                addr, role, self.transport.endpoint(addr),
                leader=Vid(leader) if leader is not None else None)
            self.obs[addr] = StaticObservations({"dist_x": 50.0, "dist_y": 3.5, "speed": 20.0})
        self.choice = choice
        self.cue = cue
        self.since: dict[int, tuple[str, int]] = {}
        self.events: list = []
        self.outputs: dict[int, list] = {a: [] for a in self.vehicles}
        self.period = 0

    def step(self) -> None:
        from picc.runtime import Vid

        now = round(self.period * 0.1, 6)
        self.period += 1
        for addr, v in self.vehicles.items():
            out = v.step(now, self.obs[addr])
            self.outputs[addr].append(out)
            self.events.extend(out.events)
            for req in out.requests:
                assert req.name == "join_ok"
                chosen = self.choice.get(addr)
                v.answer(req.token, [chosen is not None and req.args[0] == Vid(chosen)])
            mode = v.mode
            entered = self.since.get(addr)
            if entered is None or entered[0] != mode:
                self.since[addr] = (mode, self.period)
            elif mode in self.WAITING and self.period - entered[1] >= self.cue:
                name, param = self.WAITING[mode]
                target = v.leader_vars.get("L")
                self.obs[addr].set(name, target, value=v.params[param])

    def run(self, periods: int) -> None:
        for _ in range(periods):
            self.step()

    def messages(self) -> list[tuple[str, int, int | None, tuple]]:
        """The π-level messages between vehicles, in order: (kind, from, to, values)."""
        out = []
        for e in self.events:
            if e.kind == "bcast":
                out.append(("bcast", e.vehicle, None, e.values))
            elif e.kind == "send" and e.peer is not None and e.peer != e.vehicle:
                out.append(("send", e.vehicle, e.peer, e.values))
        return out


@pytest.fixture
def road(platoon: ModuleType) -> Callable[..., ScriptedRoad]:
    def make(roles: dict[int, tuple[str, int | None]], choice: dict[int, int],
             cue: int = 2) -> ScriptedRoad:
        return ScriptedRoad(platoon, roles, choice, cue)

    return make
