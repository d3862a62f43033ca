"""The simulator's compile cache is keyed by every file the spec reads
(issue 16): an edit to an imported file compiles a new package, never serves
the stale one."""

from __future__ import annotations

from pathlib import Path

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.compiled import load

EXAMPLE = Path("examples/platoon/platoon.pi").read_text(encoding="utf-8")
EXTRA = "\nbehavior Extra {\n    Extra = 'drive . Extra\n}\nrole Extra : LeaderHA\n"


def _load(path: Path):
    diags = Diagnostics()
    ctl = load(str(path), diags, SourceMap())
    assert ctl is not None, [d.message for d in diags]
    return ctl


def test_an_edit_to_an_imported_file_is_a_new_package(tmp_path: Path) -> None:
    (tmp_path / "proto.pi").write_text(EXAMPLE, encoding="utf-8")
    main = tmp_path / "main.pi"
    main.write_text('import "proto.pi"\n', encoding="utf-8")
    first = _load(main)
    assert "Extra" not in first.program.behaviors
    again = _load(main)
    assert again.package == first.package                 # nothing changed: the same one
    (tmp_path / "proto.pi").write_text(EXAMPLE + EXTRA, encoding="utf-8")
    second = _load(main)
    assert second.package != first.package and not second.from_cache
    assert "Extra" in second.program.behaviors


def test_an_edit_two_imports_down_is_seen(tmp_path: Path) -> None:
    (tmp_path / "deep.pi").write_text(EXAMPLE, encoding="utf-8")
    (tmp_path / "mid.pi").write_text('import "deep.pi"\n', encoding="utf-8")
    main = tmp_path / "main.pi"
    main.write_text('import "mid.pi"\n', encoding="utf-8")
    first = _load(main)
    (tmp_path / "deep.pi").write_text(EXAMPLE + EXTRA, encoding="utf-8")
    second = _load(main)
    assert second.package != first.package and "Extra" in second.program.behaviors


def _count_parses(monkeypatch) -> list[str]:
    import picc.driver
    calls: list[str] = []
    real = picc.driver.load

    def counting(path, diags, sources):
        calls.append(path)
        return real(path, diags, sources)

    monkeypatch.setattr(picc.driver, "load", counting)
    return calls


def test_loading_the_same_spec_again_does_not_parse_it(tmp_path: Path, monkeypatch) -> None:
    """A campaign loads the spec once per run: after the first, the imports'
    digest is reused (their texts compared, not parsed) while nothing changed."""
    (tmp_path / "proto.pi").write_text(EXAMPLE, encoding="utf-8")
    main = tmp_path / "main.pi"
    main.write_text('import "proto.pi"\n', encoding="utf-8")
    calls = _count_parses(monkeypatch)
    first = _load(main)
    parsed = len(calls)                   # the digest's parse, and the compiler's on a miss
    assert parsed >= 1
    for _ in range(3):
        assert _load(main).package == first.package
    assert len(calls) == parsed
    main.write_text('import "proto.pi"\n\n', encoding="utf-8")     # the spec itself edited
    assert _load(main).package != first.package
    assert len(calls) > parsed


def test_a_spec_without_imports_is_keyed_without_a_parse(tmp_path: Path, monkeypatch) -> None:
    """A spec whose text has no `import` keyword imports nothing: its key is
    the digest of no files, the one a parse of it gives, found without one."""
    from picc.sim import compiled
    assert b"import" not in EXAMPLE.encode()
    spec = tmp_path / "spec.pi"
    spec.write_text(EXAMPLE, encoding="utf-8")
    calls = _count_parses(monkeypatch)
    assert compiled._imports_digest(str(spec), spec.read_bytes()) == compiled.hashlib.sha256().digest()
    assert calls == []
    # the same text with the word in a comment takes the parse, and the same key
    commented = tmp_path / "commented.pi"
    commented.write_text("# nothing to import here\n" + EXAMPLE, encoding="utf-8")
    assert compiled._imports_digest(str(commented), commented.read_bytes()) == (
        compiled.hashlib.sha256().digest())
    assert calls == [str(commented)]
    # and a spec that does import is still keyed by the imported file's text
    (tmp_path / "proto.pi").write_text(EXAMPLE, encoding="utf-8")
    main = tmp_path / "main.pi"
    main.write_text('import "proto.pi"\n', encoding="utf-8")
    assert compiled._imports_digest(str(main), main.read_bytes()) != (
        compiled.hashlib.sha256().digest())


def test_an_import_retargeted_or_rewritten_after_the_memo_is_seen(tmp_path: Path) -> None:
    (tmp_path / "a.pi").write_text(EXAMPLE, encoding="utf-8")
    (tmp_path / "b.pi").write_text(EXAMPLE + EXTRA, encoding="utf-8")
    link = tmp_path / "proto.pi"
    link.symlink_to(tmp_path / "a.pi")
    main = tmp_path / "main.pi"
    main.write_text('import "proto.pi"\n', encoding="utf-8")
    first = _load(main)
    link.unlink()
    link.symlink_to(tmp_path / "b.pi")                              # same path, other file
    second = _load(main)
    assert second.package != first.package and "Extra" in second.program.behaviors
    (tmp_path / "b.pi").write_text(EXAMPLE, encoding="utf-8")      # same file, old text
    assert _load(main).package == first.package


def test_a_missing_import_that_appears_later_is_compiled(tmp_path: Path) -> None:
    main = tmp_path / "main.pi"
    main.write_text('import "proto.pi"\n', encoding="utf-8")
    diags = Diagnostics()
    assert load(str(main), diags, SourceMap()) is None
    assert any(d.code == "E0010" for d in diags)
    (tmp_path / "proto.pi").write_text(EXAMPLE, encoding="utf-8")
    assert "Leader" in " ".join(_load(main).program.behaviors)


def test_another_picc_version_is_a_new_package(tmp_path: Path, monkeypatch) -> None:
    from picc.sim import compiled
    spec = tmp_path / "spec.pi"
    spec.write_text(EXAMPLE, encoding="utf-8")
    first = _load(spec)
    monkeypatch.setattr(compiled, "__version__", compiled.__version__ + ".post1")
    second = _load(spec)
    assert second.package != first.package and not second.from_cache
