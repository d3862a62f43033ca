"""The example's generated package equals the golden record, byte for byte.

Refresh (see tests/golden/README.md), from the repository root:
    .venv/bin/python -m picc compile examples/platoon/platoon.pi -o tests/golden
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

GOLDEN = ROOT / "tests" / "golden" / "platoon"
REFRESH = ".venv/bin/python -m picc compile examples/platoon/platoon.pi -o tests/golden"


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and "__pycache__" not in p.parts}


def test_generated_package_matches_the_golden_record(platoon_dir: Path) -> None:
    fresh, golden = _tree(platoon_dir / "platoon"), _tree(GOLDEN)
    assert sorted(fresh) == sorted(golden), f"files differ; refresh with: {REFRESH}"
    for name in fresh:
        assert fresh[name] == golden[name], f"{name} differs; refresh with: {REFRESH}"


def test_golden_record_has_a_module_per_behavior_and_automaton() -> None:
    names = {p.name for p in GOLDEN.iterdir()}
    assert {"behavior_leader.py", "behavior_follower.py", "behavior_joiner.py",
            "automaton_leader_ha.py", "automaton_follower_ha.py", "automaton_joiner_ha.py",
            "controller.py", "__init__.py"} <= names
