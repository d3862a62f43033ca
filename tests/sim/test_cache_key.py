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
