"""The verifier's compiled inner loop (picc/verify/_native): loaded only when
it was built from the sources as they are, all of it or none, and it explores
exactly what the interpreted modules explore — the same states in the same
order, the same parents and transitions, verdicts and counterexamples."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from picc.verify import _native

from .helpers import LOCKED, PLATOON, ROOT, spec, verify
from .test_spin import CORPUS, TIMED

NATIVE, WHY = _native.status()
needs_build = pytest.mark.skipif(not NATIVE, reason=f"the verifier runs {WHY}")


def _fake_build(tmp: Path, files: dict[str, str], exts: list[str] | None = None) -> Path:
    """A source tree under ``tmp`` and a build folder recording its stamp, with
    (empty) extension files named as a build names them."""
    for rel, text in files.items():
        (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp / rel).write_text(text)
    paths = sorted(tmp / rel for rel in files)
    s = _native.stamp(paths, tmp)
    folder = tmp / "build"
    folder.mkdir()
    suffix = _native.importlib.machinery.EXTENSION_SUFFIXES[0]
    lib = _native.group_name(s).rsplit(".", 1)[1] + "__mypyc"
    for name in exts if exts is not None else [lib, *_native.MODULES]:
        (folder / (name + suffix)).write_bytes(b"")
    record = {"stamp": s, "python": sys.implementation.cache_tag,
              "files": [p.relative_to(tmp).as_posix() for p in paths]}
    (folder / _native.BUILD).write_text(json.dumps(record))
    return folder


def test_a_fresh_build_is_loaded_and_any_edit_makes_it_stale(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("PICC_NATIVE", raising=False)
    files = {"picc/verify/explore.py": "X = 1\n", "picc/runtime/ir.py": "Y = 2\n"}
    folder = _fake_build(tmp_path, files)
    found, why = _native.check(folder, tmp_path)
    assert found is not None and set(_native.MODULES) <= set(found), why
    # an edited compiled module, or an edited module it imports: the .py run
    for rel, text in files.items():
        p = tmp_path / rel
        p.write_text(text + "# edited\n")
        found, why = _native.check(folder, tmp_path)
        assert found is None and "sources changed" in why
        p.write_text(text)
    assert _native.check(folder, tmp_path)[0] is not None
    # a source deleted
    (tmp_path / "picc/runtime/ir.py").unlink()
    assert _native.check(folder, tmp_path)[0] is None


def test_an_incomplete_or_foreign_build_is_not_loaded(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("PICC_NATIVE", raising=False)
    files = {"picc/verify/explore.py": "X = 1\n"}
    # one module's extension missing: none is loaded
    folder = _fake_build(tmp_path / "a", files, exts=list(_native.MODULES))
    found, why = _native.check(folder, tmp_path / "a")
    assert found is None and "incomplete" in why
    # built for another interpreter
    folder = _fake_build(tmp_path / "b", files)
    record = json.loads((folder / _native.BUILD).read_text())
    (folder / _native.BUILD).write_text(json.dumps(dict(record, python="cpython-99")))
    found, why = _native.check(folder, tmp_path / "b")
    assert found is None and "cpython-99" in why
    # no build at all, a garbled record, and the switch to turn it off
    (folder / _native.BUILD).write_text("{")
    assert _native.check(folder, tmp_path / "b")[0] is None
    assert _native.check(tmp_path, tmp_path)[0] is None
    folder = _fake_build(tmp_path / "c", files)
    monkeypatch.setenv("PICC_NATIVE", "0")
    found, why = _native.check(folder, tmp_path / "c")
    assert found is None and "PICC_NATIVE=0" in why


def test_sources_are_the_compiled_modules_and_what_they_import() -> None:
    names = {p.relative_to(_native.ROOT).as_posix() for p in _native.sources()}
    assert {f"picc/verify/{m}.py" for m in _native.MODULES} <= names
    # imported by the compiled modules, directly or through another
    assert {"picc/verify/model.py", "picc/runtime/ir.py", "picc/runtime/values.py",
            "picc/runtime/kinds.py", "picc/verify/properties.py"} <= names
    assert "picc/verify/promela.py" not in names


def _probe(root: Path, env: dict[str, str] | None = None) -> dict[str, Any]:
    code = ("import json; from picc.verify import _native; import picc.verify.explore as e;"
            "import picc.verify.state as s;"
            "print(json.dumps({'status': _native.status(), 'explore': e.__file__,"
            " 'state': s.__file__, 'edited': getattr(e, 'EDITED', None)}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(root), **(env or {})},
                         timeout=120, check=True)
    return json.loads(out.stdout)


@needs_build
def test_an_edited_checkout_runs_its_edited_source(tmp_path: Path) -> None:
    """A copy of the package with its build: compiled as it is; once
    explore.py (or a module it imports) is edited, the edited .py runs."""
    shutil.copytree(Path(ROOT) / "picc", tmp_path / "picc",
                    ignore=shutil.ignore_patterns("__pycache__", "_kernels_aot_*"))
    got = _probe(tmp_path)
    assert got["status"][0] is True
    assert not str(got["explore"]).endswith(".py") and not str(got["state"]).endswith(".py")
    explore = tmp_path / "picc" / "verify" / "explore.py"
    explore.write_text(explore.read_text() + "\nEDITED = 1\n")
    got = _probe(tmp_path)
    assert got["status"][0] is False and "sources changed" in str(got["status"][1])
    assert got["explore"] == str(explore) and got["edited"] == 1
    assert str(got["state"]).endswith("state.py")       # all or none
    explore.write_text(explore.read_text().replace("\nEDITED = 1\n", ""))
    assert _probe(tmp_path)["status"][0] is True
    model = tmp_path / "picc" / "verify" / "model.py"
    model.write_text(model.read_text() + "\n# edited\n")
    assert _probe(tmp_path)["status"][0] is False
    assert _probe(tmp_path, {"PICC_NATIVE": "0"})["status"][1] == "interpreted (PICC_NATIVE=0)"


# explorations compared: the SPIN corpus (with its timed and faulty specs),
# larger platoon instances, with and without the reductions, the periodic
# schedule, and instances whose properties fail (counterexamples)
CASES: list[tuple[str, str, str, dict[str, bool]]] = [
    (PLATOON, "Leader, Follower x3, Joiner@2, Joiner@3, Joiner@4", "", {}),
    (PLATOON, "Leader, Follower x2, Joiner@2 x2", "", {}),
    (PLATOON, "Leader, Follower x2, Joiner x2", "", {"symmetry": False}),
    (PLATOON, "Leader, Follower, Joiner", "", {"por": False}),
    (LOCKED, "Leader, Follower x3, Joiner@2, Joiner@3, Joiner@4", "", {}),
    (LOCKED, "Leader, Follower, Joiner", "crash", {}),
    (PLATOON, "Leader, Follower, Joiner", "loss", {}),
    (os.path.join(ROOT, "examples", "platoon", "robust.pi"), "Leader, Follower", "loss", {}),
    (spec("handshake"), "Leader, Follower", "loss,crash", {}),
    (spec("timed/beacon"), "Leader, Follower", "crash", {}),
    (spec("timed/retry"), "Leader, Follower", "loss,crash", {}),
    (spec("bcopies"), "Leader, Follower x2", "", {}),
    *[(p, i, "", {}) for p, i in CORPUS],
    *[(p, i, f, {}) for p, i, f in TIMED],
]


def digest(cases: list[tuple[str, str, str, dict[str, bool]]]) -> list[str]:
    """Per exploration, a hash of its states in order, parents, transitions,
    verdicts and counterexamples' steps."""
    out = []
    for path, instance, faults, kw in cases:
        fs = frozenset(f for f in faults.split(",") if f)
        rep = verify(path, instance, faults=fs, symmetry=kw.get("symmetry", True),
                     por=kw.get("por", True))
        res = rep.result
        h = hashlib.sha256()
        h.update(repr((res.states, res.transitions, res.complete, list(res.parents))).encode())
        for s in res.store:
            h.update(repr(s).encode())
        for v in rep.verdicts:
            h.update(repr((v.name, v.holds, v.reason, v.labels,
                           [repr(st) for st in v.steps])).encode())
        out.append(f"{os.path.basename(path)} [{instance}] {faults} {kw}: "
                   f"{res.states} states {h.hexdigest()[:16]}")
    return out


@needs_build
def test_compiled_and_interpreted_explore_the_same() -> None:
    code = ("import json, sys; from tests.verify.test_native import CASES, digest;"
            "from picc.verify import _native;"
            "print(json.dumps([_native.status()[0], digest(CASES)]))")
    runs = {}
    for flag in ("1", "0"):
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                             text=True, env={**os.environ, "PICC_NATIVE": flag},
                             timeout=600, check=True)
        compiled, runs[flag] = json.loads(out.stdout)
        assert compiled == (flag == "1")
    assert runs["1"] == runs["0"]
    assert len(runs["1"]) == len(CASES)
