"""Hostile specs: names that are Python keywords, builtins, dunders or runtime
names, comments and file names holding Python code.  The output is valid,
lint- and type-clean, equivalent to the lowered tables, and runs nothing at
import."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import tokenize
from pathlib import Path

import pytest
from codegen_helpers import assert_same_tables, compile_to, import_package

import picc
from picc.driver import compile_file
from picc.runtime import ir

HERE = Path(__file__).resolve().parent
PICC_ROOT = Path(picc.__file__).resolve().parent.parent
EVIL_NAME = "evil'); import os; os.system('touch PWNED'); ('.pi"
EVIL_TEXT = '''# an imported file whose name is Python code
behavior Evil {
    Evil = 'exec . Evil    # """; import os; os.system("touch PWNED")
}
'''
SPEC_NAMES = {"class", "import", "__init__", "self", "print", "os", "exec", "eval",
              "__import__", "None", "Vehicle", "Print", "Os", "Import"}

_SENTINEL = r"""
import builtins, json, os, sys
events = []
def hook(event, args):
    if event in ("os.system", "subprocess.Popen", "os.posix_spawn", "os.exec", "os.spawn",
                 "os.fork", "os.remove", "os.rename", "shutil.rmtree", "socket.connect"):
        events.append(event)
    if event == "open" and len(args) > 1 and isinstance(args[1], str) and \
            any(c in args[1] for c in "wax+"):
        events.append("open-for-write " + str(args[0]))
sys.addaudithook(hook)
printed = []
builtins.print = lambda *a, **k: printed.append(a)
sys.path.insert(0, sys.argv[1])
import hostile
from picc.runtime import MemoryTransport, StaticObservations
v = hostile.VehicleController(1, "Print", MemoryTransport().endpoint(1))
cmds = [v.step(0.1 * k, StaticObservations(default=0.0)).commands for k in range(3)]
sys.stdout.write(json.dumps({"events": events, "printed": len(printed),
                             "roles": list(hostile.ROLES), "commands": repr(cmds)}))
"""


@pytest.fixture(scope="module")
def hostile_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    (folder / "hostile.pi").write_text((HERE / "specs" / "hostile.pi").read_text())
    (folder / EVIL_NAME).write_text(EVIL_TEXT)
    out = folder / "out"
    compile_to(folder / "hostile.pi", out)
    return out


def _own_modules(out: Path) -> list[Path]:
    # can_interface.py is the CAN layer's (picc.can), checked by tests/can
    return [p for p in sorted((out / "hostile").glob("*.py")) if p.name != "can_interface.py"]


def test_hostile_spec_compiles_to_valid_python(hostile_out: Path) -> None:
    files = _own_modules(hostile_out)
    assert {p.name for p in files} == {"__init__.py", "controller.py", "automaton_vehicle.py",
                                       "behavior_print.py", "behavior_none.py",
                                       "behavior_evil.py"}
    for f in files:
        compile(f.read_text(), str(f), "exec")


ALLOWED = set(ir.__all__ if hasattr(ir, "__all__") else dir(ir)) | {
    "annotations", "tuple", "dict", "str", "float", "object", "bool", "abs", "Mapping",
    "obs", "p", "v", "_obs", "_p", "_v", "observe", "BEHAVIOR", "DEFINITIONS", "STATES",
    "AUTOMATON"}


def test_spec_names_never_become_python_names(hostile_out: Path) -> None:
    """Every identifier in a behavior or automaton module is the runtime's, the
    template's, or a ``guard_`` function — none comes from the spec."""
    for f in _own_modules(hostile_out):
        if f.name in ("controller.py", "__init__.py"):
            continue                        # fixed template code (``self``, ``__init__``)
        names = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Name):
                names.add(node.id)
            elif isinstance(node, ast.Attribute):
                names.add(node.attr)
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.arg):
                names.add(node.arg)
            elif isinstance(node, ast.alias):
                names.add(node.asname or node.name)
            elif isinstance(node, ast.keyword) and node.arg:
                names.add(node.arg)
        fields = {"name", "line", "op", "chan", "args", "next", "binds", "slots", "branches",
                  "guard", "target", "subject", "arms", "default", "reply", "entry", "params",
                  "definitions", "states", "signals_out", "signals_in", "path", "variables",
                  "initial", "initial_resets", "modes", "inputs", "outputs", "longitudinal",
                  "lateral", "transitions", "signal", "guard_text", "resets", "emits",
                  "become", "priority", "law", "unit", "value", "__future__", "picc.runtime.ir",
                  "collections.abc"}
        extra = {n for n in names - ALLOWED - fields if not n.startswith("guard_")}
        assert not extra, (f.name, extra)
        assert not ({n for n in names if n.startswith("guard_")} & SPEC_NAMES)


def test_spec_text_in_comments_is_escaped_and_stays_a_comment(hostile_out: Path) -> None:
    for f in _own_modules(hostile_out):
        with f.open("rb") as fh:
            for tok in tokenize.tokenize(fh.readline):
                if tok.type == tokenize.COMMENT:
                    assert tok.string.isascii() and tok.string.isprintable(), tok.string
        text = f.read_text()
        # the code in the spec's comments is there, but only inside comments
        for line in text.splitlines():
            if "os.system" in line and not line.lstrip().startswith(("#", "State(", "path=")):
                pytest.fail(f"{f.name}: spec code outside a comment or literal: {line}")


def test_file_names_with_code_become_string_literals(hostile_out: Path) -> None:
    text = (hostile_out / "hostile" / "behavior_evil.py").read_text()
    assert f"    path={EVIL_NAME!r},\n" in text


def test_import_runs_nothing_and_the_controller_works(hostile_out: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(PICC_ROOT)}
    run = subprocess.run([sys.executable, "-c", _SENTINEL, str(hostile_out)], cwd=hostile_out,
                         env=env, capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["events"] == [] and result["printed"] == 0
    assert not list(hostile_out.rglob("PWNED")) and not (hostile_out / "PWNED").exists()
    assert result["roles"] == ["Print", "None", "Evil"]
    assert result["commands"] == repr([(("exec", ()),)] * 3)


def test_hostile_output_is_equivalent_to_the_lowered_tables(hostile_out: Path) -> None:
    spec = hostile_out.parent / "hostile.pi"
    table = compile_file(str(spec)).table
    assert table is not None
    module = import_package(hostile_out, "hostile")
    assert_same_tables(module.PROGRAM, table)
    # the shadowing binders got slots of their own
    assert table.behaviors["Print"].definitions["End"].slots == ("self", "os", "print")


def test_ruff_and_mypy_pass_on_hostile_output(hostile_out: Path, tmp_path: Path) -> None:
    bin_dir = Path(sys.executable).parent
    names = [str(p.relative_to(hostile_out)) for p in _own_modules(hostile_out)]
    run = subprocess.run([str(bin_dir / "ruff"), "check", "--isolated", "--no-cache", *names],
                         cwd=hostile_out, capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    env = {**os.environ, "MYPYPATH": str(PICC_ROOT)}
    run = subprocess.run([str(bin_dir / "mypy"), "--strict", "--follow-imports=silent",
                          "--cache-dir", str(tmp_path / "c"), *names],
                         cwd=hostile_out, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 0, run.stdout + run.stderr


def test_package_names_are_made_safe() -> None:
    from picc.codegen.names import package_name, valid_package

    assert package_name("platoon") == "platoon"
    assert package_name("class") == "spec_class"
    assert package_name("os") == "spec_os"
    assert package_name("picc") == "spec_picc"
    assert package_name("2-lanes") == "spec_2_lanes"
    assert package_name("__init__") == "init"
    for bad in ("class", "os", "__init__", "picc", "a-b", "", "ünï"):
        assert not valid_package(bad)


CLASHES = """
behavior FooBar { FooBar = 'drive . FooBar }
behavior Foo_Bar { Foo_Bar = 'keep_dist . Foo_Bar }
behavior Takes { Takes(x) = 'x . 0 }
automaton FooBar { initial Make_Space
    mode Make_Space { x' = g_x  y' = g_y  when speed > 1.0 / align_done -> MakeSpace }
    mode MakeSpace { x' = g_x  y' = g_y  when speed < 1.0 / align_done -> Make_Space } }
automaton Foo_Bar { initial M mode M { x' = g_x  y' = g_y } }
role FooBar : FooBar
role Foo_Bar : Foo_Bar
role Takes : Foo_Bar
"""


def test_clashing_spec_names_get_distinct_python_names(compile_spec) -> None:
    out, files = compile_spec(CLASHES, stem="clash")
    assert {"clash/behavior_foo_bar.py", "clash/behavior_foo_bar_2.py",
            "clash/automaton_foo_bar.py", "clash/automaton_foo_bar_2.py"} <= set(files)
    text = files["clash/automaton_foo_bar.py"]
    assert "def guard_make_space_0(" in text and "def guard_make_space_0_2(" in text
    module = import_package(out, "clash")
    assert module.ROLES == ("FooBar", "Foo_Bar")           # Takes needs an argument
    assert module.PROGRAM.behaviors["Foo_Bar"].name == "Foo_Bar"
    from picc.runtime import MemoryTransport, StaticObservations

    bus = MemoryTransport()
    a = module.VehicleController(1, "FooBar", bus.endpoint(1))
    b = module.VehicleController(2, "Foo_Bar", bus.endpoint(2))
    obs = StaticObservations({"speed": 2.0})
    outs = [(a.step(0.1 * k, obs), b.step(0.1 * k, obs)) for k in range(3)]
    assert [o.commands for o, _ in outs] == [(("drive", ()),)] * 3
    assert [o.commands for _, o in outs] == [(("keep_dist", ()),)] * 3
    assert outs[0][0].mode == "MakeSpace" and outs[0][1].automaton == "Foo_Bar"
