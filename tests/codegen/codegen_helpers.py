"""Helpers for the code generator's tests: compiling specs to packages on
disk, importing them, running generated controllers over the in-memory
transport with a scripted low-level layer, comparing tables."""

from __future__ import annotations

import importlib
import sys
import typing
from pathlib import Path
from types import ModuleType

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

    WAITING: typing.ClassVar[dict[str, tuple[str, str]]] = {"MakeSpace": ("dist_x", "d_x"), "InitiateJoin": ("dist_x", "d_x"),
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



def assert_same_tables(gen: object, table: object) -> None:
    """The tables a generated package builds equal the lowered ones; guards
    (functions there, evaluators in the lowered table) agree on sample inputs."""
    from picc.runtime import StaticObservations, Vid
    from picc.runtime.ir import ProgramTable

    assert isinstance(gen, ProgramTable) and isinstance(table, ProgramTable)
    assert list(gen.behaviors) == list(table.behaviors)
    for name, b in table.behaviors.items():
        g = gen.behaviors[name]
        assert g.states == b.states, name
        assert g.definitions == b.definitions, name
        assert (g.signals_out, g.signals_in) == (b.signals_out, b.signals_in)
    assert gen.roles == table.roles and gen.interface == table.interface
    assert gen.spec_hash == table.spec_hash
    assert list(gen.automata) == list(table.automata)
    for name, a in table.automata.items():
        ga = gen.automata[name]
        assert (ga.params, ga.variables, ga.initial, ga.initial_resets, ga.inputs, ga.outputs,
                ga.line) == (a.params, a.variables, a.initial, a.initial_resets, a.inputs,
                             a.outputs, a.line)
        assert list(ga.modes) == list(a.modes)
        for mname, m in a.modes.items():
            gm = ga.modes[mname]
            assert (gm.longitudinal, gm.lateral, gm.line) == (m.longitudinal, m.lateral, m.line)
            for t, gt in zip(m.transitions, gm.transitions, strict=True):
                assert (t.signal, t.guard_text, t.resets, t.emits, t.target, t.become,
                        t.priority, t.line) == (gt.signal, gt.guard_text, gt.resets, gt.emits,
                                                gt.target, gt.become, gt.priority, gt.line)
                assert (t.guard is None) == (gt.guard is None)
                if t.guard is None or gt.guard is None:
                    continue
                p = {k: v.default for k, v in a.params.items()}
                lv = {v: Vid(n + 1) for n, v in enumerate(a.variables)}
                for d in (0.0, 0.4, 1.5, 2.9, 3.0, 3.6, 9.4, 9.6, 10.0, 10.5, 11.0, -3.0):
                    obs = StaticObservations(default=d)
                    assert t.guard(obs, p, lv) == gt.guard(obs, p, lv), (t.guard_text, d)
