"""The verifier's inner loop compiled ahead of time with mypyc, and never stale.

``setup.py`` compiles :data:`MODULES` (the explorer, the state and its
canonical form, the successor function, the partial-order reduction's
analysis, the periodic schedule's successor function, a subclass of the
interleaving one; the model's tables and the properties they call per
state) with mypyc into this folder: a shared library
``g<stamp>__mypyc`` and one small extension per module (``explore.*.so``
...), named here, not beside the sources, so that Python's own import never
picks them up.  ``BUILD`` records the stamp, a hash of every source the
compiled code was made from (the compiled modules and the picc modules they
import, transitively), and is written last, once every extension is built.

:func:`install` (called by ``picc/verify/__init__.py``) puts a finder in
front of Python's: it loads the compiled ``picc.verify.explore`` (and the
others) only if the stamp of the sources as they are now is the recorded one,
and all of them or none.  A checkout whose ``explore.py`` was edited after the
build runs the edited ``.py`` (rebuild with ``pip install -e .``);
``PICC_NATIVE=0`` in the environment runs the ``.py`` always.  :func:`status`
says which is in use and why.

Standard library only at import: ``setup.py`` imports it before anything is
installed.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

PACKAGE = "picc.verify"
MODULES = ("explore", "state", "step", "por", "periodic", "model", "properties")
HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]            # the folder that holds the picc package
BUILD = "BUILD"


def _module_path(name: str, root: Path) -> Path | None:
    base = root.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def sources(root: Path = ROOT) -> list[Path]:
    """The compiled modules' sources and those of the picc modules they import,
    transitively (what the compiled code's assumptions may rest on)."""
    todo = [f"{PACKAGE}.{m}" for m in MODULES]
    seen: dict[str, Path] = {}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_path(name, root)
        if path is None:
            continue
        seen[name] = path
        for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                todo.append(node.module)
            elif isinstance(node, ast.Import):
                todo.extend(a.name for a in node.names)
        todo = [t for t in todo if t == "picc" or t.startswith("picc.")]
    return sorted(seen.values())


def stamp(files: Sequence[Path], root: Path = ROOT) -> str:
    """A hash of the files' paths (relative to ``root``) and contents."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:20]


def group_name(s: str) -> str:
    return f"{PACKAGE}._native.g{s}"


def _files(folder: Path, record: dict[str, Any]) -> dict[str, Path] | None:
    """The extension files of a build, by module, or None if one is missing."""
    found: dict[str, Path] = {}
    lib = group_name(record["stamp"]).rsplit(".", 1)[1] + "__mypyc"
    for name in (lib, *MODULES):
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            p = folder / (name + suffix)
            if p.is_file():
                found[name] = p
                break
        else:
            return None
    return found


def check(folder: Path = HERE, root: Path = ROOT) -> tuple[dict[str, Path] | None, str]:
    """The compiled modules to load (by name) and why; None: use the .py."""
    if os.environ.get("PICC_NATIVE", "1") == "0":
        return None, "interpreted (PICC_NATIVE=0)"
    try:
        record = json.loads((folder / BUILD).read_text())
    except (OSError, ValueError):
        return None, "interpreted (not compiled: no build of the verifier's modules)"
    if record.get("python") != sys.implementation.cache_tag:
        return None, f"interpreted (compiled for {record.get('python')}, not {sys.implementation.cache_tag})"
    files = [root / f for f in record.get("files", [])]
    try:
        now = stamp(files, root)
    except OSError:
        now = ""
    if now != record.get("stamp"):
        return None, ("interpreted (sources changed since the compiled build: "
                      "rebuild with pip install -e .)")
    found = _files(folder, record)
    if found is None:
        return None, "interpreted (compiled build incomplete)"
    return found, f"compiled (mypyc, {record['stamp']})"


class _Finder(importlib.abc.MetaPathFinder):
    def __init__(self, found: dict[str, Path]) -> None:
        self.found = {f"{PACKAGE}.{m}": found[m] for m in MODULES}

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        where = self.found.get(fullname)
        if where is None:
            return None
        loader = importlib.machinery.ExtensionFileLoader(fullname, str(where))
        return importlib.util.spec_from_file_location(fullname, where, loader=loader)


_STATUS: tuple[bool, str] | None = None


def install() -> None:
    """Load the compiled modules from now on, if they are fresh (once)."""
    global _STATUS
    if _STATUS is not None:
        return
    found, why = check()
    if found is not None:
        sys.meta_path.insert(0, _Finder(found))
    _STATUS = (found is not None, why)


def status() -> tuple[bool, str]:
    """Whether the verifier's modules run compiled, and why (or why not)."""
    install()
    assert _STATUS is not None
    loaded = sys.modules.get(f"{PACKAGE}.explore")
    if loaded is not None and _STATUS[0] != (not str(loaded.__file__).endswith(".py")):
        return (not _STATUS[0], "explore imported before the finder was installed")
    return _STATUS


# -- for the build (setup.py, which runs mypyc) -------------------------------


def record(root: Path = ROOT) -> dict[str, Any]:
    """What ``BUILD`` records of a build of the sources as they are now."""
    files = sources(root)
    return {"stamp": stamp(files, root), "python": sys.implementation.cache_tag,
            "files": [f.relative_to(root).as_posix() for f in files]}


def clean(folder: Path) -> None:
    """Remove a previous build from ``folder`` (BUILD first: never a half build)."""
    (folder / BUILD).unlink(missing_ok=True)
    for p in folder.iterdir():
        # every extension here is a build's (one of a module no longer
        # compiled included)
        if p.suffix in (".so", ".pyd"):
            p.unlink()
