"""The parser's tables, kept in picc's cache folder (picc.syntax.parser.build_parser):
the same trees and diagnostics whether they were built, loaded, rebuilt over
a damaged file, or built in memory for want of a writable folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from picc.diagnostics import Diagnostics
from picc.syntax import parser as P

ROOT = Path(__file__).resolve().parents[2]
SPECS = sorted((ROOT / "examples").rglob("*.pi")) + sorted(
    (ROOT / "tests" / "frontend" / "corpus").rglob("*.pi"))
BAD = "behavior B(x) = x<y> . \nbehavior C = (nu k) ( | ) \n"


def trees() -> list:
    """Every shipped spec parsed afresh (a new parser object from the current cache
    folder), and the diagnostics of a spec with syntax errors."""
    P._lark.cache_clear()
    P.bare_lark.cache_clear()
    got = []
    for spec in SPECS:
        d = Diagnostics()
        got.append((P.parse(spec.read_text(encoding="utf-8"), str(spec), d), d.sorted()))
    d = Diagnostics()
    P.parse(BAD, "bad.pi", d)
    got.append([(x.code, x.message, x.span) for x in d.sorted()])
    return got


@pytest.fixture(autouse=True)
def _fresh_parsers():
    yield
    P._lark.cache_clear()           # later tests get a parser of their own cache folder
    P.bare_lark.cache_clear()


def test_tables_are_cached_and_give_the_same_trees(tmp_path, monkeypatch):
    assert len(SPECS) >= 30
    monkeypatch.setenv("PICC_CACHE_DIR", str(tmp_path / "cache"))
    built = trees()
    folder = tmp_path / "cache" / "parsers"
    files = sorted(p.name for p in folder.iterdir())
    # one file per parser (with the AST builder, and lark's bare trees for the
    # words of a syntax error), and the lock
    assert [f.split("-")[0] for f in files] == [".lock", "bare", "spec"], files
    stamps = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    loaded = trees()
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == stamps   # read, not rewritten
    assert loaded == built
    assert built[-1], "the bad spec has syntax errors"


def test_a_damaged_file_is_built_again(tmp_path, monkeypatch):
    monkeypatch.setenv("PICC_CACHE_DIR", str(tmp_path / "cache"))
    good = trees()
    tables = sorted((tmp_path / "cache" / "parsers").glob("*.lark"))
    assert len(tables) == 2
    for f in tables:
        f.write_bytes(b"not a parser\n" + bytes(range(256)))
    assert trees() == good
    for f in tables:                                          # written anew, loadable
        assert not f.read_bytes().startswith(b"not a parser")
    stamps = [f.stat().st_mtime_ns for f in tables]
    assert trees() == good
    assert [f.stat().st_mtime_ns for f in tables] == stamps


def test_without_a_writable_cache_folder_the_parser_is_built_in_memory(tmp_path, monkeypatch):
    monkeypatch.setenv("PICC_CACHE_DIR", str(tmp_path / "cache"))
    good = trees()
    blocker = tmp_path / "a-file"
    blocker.write_text("", encoding="utf-8")
    monkeypatch.setenv("PICC_CACHE_DIR", str(blocker / "cache"))   # a folder under a file
    assert trees() == good
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "parsers").mkdir()
    (ro / "parsers").chmod(0o500)
    try:
        monkeypatch.setenv("PICC_CACHE_DIR", str(ro))
        assert trees() == good
        assert list((ro / "parsers").iterdir()) == [] or _root()   # root writes anyway
    finally:
        (ro / "parsers").chmod(0o700)


def test_a_folder_without_locks_still_gives_the_parser(tmp_path, monkeypatch):
    fcntl = pytest.importorskip("fcntl")
    monkeypatch.setenv("PICC_CACHE_DIR", str(tmp_path / "cache"))
    good = trees()

    tried = []

    def no_locks(*args, **kwargs):
        tried.append(args)
        raise OSError(37, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    assert trees() == good                                   # loaded
    for f in (tmp_path / "cache" / "parsers").glob("*.lark"):
        f.unlink()
    assert trees() == good                                   # built and written
    assert len(tried) == 4 and len(list((tmp_path / "cache" / "parsers").glob("*.lark"))) == 2


def _root() -> bool:
    """Whether this process can write into a read-only folder (root can)."""
    import os
    return os.geteuid() == 0


def test_processes_starting_together_share_one_good_file(tmp_path):
    """Four processes on an empty cache folder at once (as a campaign's workers
    start): each parses the same, and the file left behind loads as it is."""
    import hashlib
    import os
    import subprocess
    import sys

    code = ("import sys, hashlib\n"
            "from picc.diagnostics import Diagnostics\n"
            "from picc.syntax.parser import parse\n"
            "t = open(sys.argv[1], encoding='utf-8').read()\n"
            "print(hashlib.sha256(repr(parse(t, sys.argv[1], Diagnostics())).encode()).hexdigest())\n")
    spec = ROOT / "examples" / "platoon" / "robust.pi"
    env = {**os.environ, "PICC_CACHE_DIR": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", code, str(spec)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(4)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    assert all(not e for _, e in outs), [e for _, e in outs]
    here = hashlib.sha256(repr(P.parse(spec.read_text(encoding="utf-8"), str(spec),
                                       Diagnostics())).encode()).hexdigest()
    assert {o.strip() for o, _ in outs} == {here}
    table = next((tmp_path / "cache" / "parsers").glob("spec-*.lark"))
    stamp = table.stat().st_mtime_ns
    again = subprocess.run([sys.executable, "-c", code, str(spec)], env=env, check=False,
                           capture_output=True, text=True, timeout=120)
    assert again.stdout.strip() == here and table.stat().st_mtime_ns == stamp
