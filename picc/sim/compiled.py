"""The spec's generated controllers, compiled once and cached.

:func:`load` runs picc's own pipeline (check → lower → generate, the same as
``picc compile``) on the scenario's spec, writes the package under the cache
directory — ``$PICC_CACHE_DIR``, else ``$XDG_CACHE_HOME/picc``, else
``~/.cache/picc`` — in a folder named by a hash of the spec text, the path and
text of every file it imports (transitively), the picc version and the
compiler's own sources, and imports it.  A second run with
the same spec imports the cached package without compiling.  The simulator then makes every vehicle a
``VehicleController`` of that package (composed with the plant, never
subclassed from it) and uses its generated ``can_interface`` as the CAN codec.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from picc import __version__
from picc.diagnostics import Diagnostics, SourceMap, split_lines
from picc.paths import cache_root

if TYPE_CHECKING:
    from picc.runtime.ir import ProgramTable


@dataclass(frozen=True)
class Controllers:
    """The imported generated package."""

    package: str
    controller: ModuleType          # <package>.controller: PROGRAM, VehicleController
    codec: ModuleType               # <package>.can_interface
    program: ProgramTable
    path: Path
    from_cache: bool


_LOADED: dict[str, Controllers] = {}
_COMPILER: list[bytes] = []


def _compiler_digest() -> bytes:
    """A hash of the compiler's own sources (front end, lowering, code
    generation, CAN layer, templates), so that a changed compiler never
    serves a stale cached package."""
    if not _COMPILER:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent.parent
        for sub in ("syntax", "check", "lower", "codegen", "can", "runtime", "prelude"):
            for f in sorted((root / sub).rglob("*")):
                if f.suffix in (".py", ".jinja", ".lark", ".pi") and f.is_file():
                    h.update(str(f.relative_to(root)).encode())
                    h.update(f.read_bytes())
        for tdir in (root.parent / "templates", root / "_templates"):
            for f in sorted(tdir.glob("*.jinja")):
                h.update(f.name.encode())
                h.update(f.read_bytes())
        _COMPILER.append(h.digest())
    return _COMPILER[0]


_DIGESTS: dict[str, tuple[bytes, str, tuple[tuple[str, str, str], ...], bytes]] = {}
"""Per spec path: its text, its real path, (path, real path, text) of every
file it imports, and their digest, as :func:`_imports_digest` last found them."""


def _unchanged(spec_path: str, text: bytes) -> bytes | None:
    """The memoised imports digest of ``spec_path``, if the spec's text and
    every file it imports (their texts, where their paths lead) are as they were
    when it was computed: the import graph is a function of exactly these, so
    it is the digest a new parse would give."""
    from picc.driver import read_text

    memo = _DIGESTS.get(spec_path)
    if memo is None or memo[0] != text or memo[1] != os.path.realpath(spec_path):
        return None
    for path, real, body in memo[2]:
        now = read_text(path, Diagnostics())
        if now is None or os.path.realpath(path) != real or "\n".join(split_lines(now)) != body:
            return None
    return memo[3]


def _imports_digest(spec_path: str, text: bytes) -> bytes:
    """A hash of every file the spec (whose text is ``text``) imports,
    transitively (their paths and texts, as the front end reads them): an edit
    to an imported file is a new package, never a stale one.  Parsing is a
    small part of compiling, but a campaign loads the same spec for every run:
    the digest is kept per spec path and reused while nothing it covers has
    changed (the imported files are read again and compared, not parsed)."""
    if b"import" not in text:
        # no import declaration can be in it (the keyword is the literal
        # `import`): the digest of no files, without importing and running
        # the front end, most of a process's first load of a spec (each of
        # a campaign's workers, `picc simulate`)
        return hashlib.sha256().digest()
    from picc.driver import load as load_spec
    from picc.syntax.parser import no_gc

    known = _unchanged(spec_path, text)
    if known is not None:
        return known
    diags, sources = Diagnostics(), SourceMap()
    with no_gc():
        load_spec(spec_path, diags, sources)
    h = hashlib.sha256()
    files = []
    for path in sorted(sources.paths()):
        if os.path.realpath(path) == os.path.realpath(spec_path):
            continue
        body = "\n".join(sources.lines(path))
        files.append((path, os.path.realpath(path), body))
        h.update(path.encode() + b"\0" + body.encode() + b"\0")
    digest = h.digest()
    if not diags.errors():      # every import was found: the graph is all in ``files``
        _DIGESTS[spec_path] = (text, os.path.realpath(spec_path), tuple(files), digest)
    return digest


def load(spec_path: str, diags: Diagnostics, sources: SourceMap) -> Controllers | None:
    """The compiled controllers of ``spec_path``; None (with diagnostics) if it fails."""
    try:
        text = Path(spec_path).read_bytes()
    except OSError as e:
        from picc.diagnostics import Span
        diags.error("F0001", f"cannot read the spec: {e.strerror or e}", Span(spec_path, 1, 1, 1, 2))
        return None
    digest = hashlib.sha256(text + _imports_digest(spec_path, text) + __version__.encode()
                            + _compiler_digest()).hexdigest()[:16]
    package = f"picc_sim_{digest}"
    if package in _LOADED:
        return _LOADED[package]
    root = cache_root()
    where = root / package
    from_cache = (where / package / "controller.py").is_file()
    if not from_cache:
        from picc.driver import compile_file  # the front end only on a cache miss
        compiled = compile_file(spec_path, package=package)
        for path, line in compiled.checked.sources._lines.items():
            sources.add(path, "\n".join(line))
        diags.extend(compiled.checked.diags)
        if not compiled.ok:
            return None
        try:
            root.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{package}-", dir=root))
            for rel, body in compiled.files.items():
                target = tmp / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(body, encoding="utf-8")
            try:
                tmp.rename(where)
            except OSError:           # another run cached it first
                pass
        except OSError:
            # no writable cache: import from a private temporary folder
            where = Path(tempfile.mkdtemp(prefix=f"{package}-"))
            for rel, body in compiled.files.items():
                target = where / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(body, encoding="utf-8")
    sys.path.insert(0, str(where))
    try:
        controller = importlib.import_module(f"{package}.controller")
        codec = importlib.import_module(f"{package}.can_interface")
    finally:
        sys.path.remove(str(where))
    out = Controllers(package, controller, codec, controller.PROGRAM, where, from_cache)
    _LOADED[package] = out
    return out
