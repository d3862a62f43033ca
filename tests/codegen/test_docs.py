"""The example in docs/controller-api.md runs and prints what the page says."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "controller-api.md"


def test_controller_api_example_runs_as_documented(platoon, platoon_dir: Path) -> None:
    text = PAGE.read_text()
    code = re.search(r"```python\n(.*?)```", text, re.DOTALL)
    expected = re.search(r"```text\n(.*?)```", text, re.DOTALL)
    assert code and expected
    out = io.StringIO()
    sys.path.insert(0, str(platoon_dir))
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code.group(1), str(PAGE), "exec"), {"__name__": "controller_api_doc"})  # noqa: S102 -- the documented example
    finally:
        sys.path.remove(str(platoon_dir))
    assert out.getvalue() == expected.group(1)


def test_readme_controller_example_runs(platoon, platoon_dir: Path) -> None:
    """The README's "Using a generated controller" snippet runs on the generated
    example: three periods of a leader driving and a follower keeping its gap."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Using a generated controller", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert code
    out = io.StringIO()
    sys.path.insert(0, str(platoon_dir))
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code.group(1), "README.md", "exec"), {"__name__": "readme_example"})  # noqa: S102 -- the documented example
    finally:
        sys.path.remove(str(platoon_dir))
    lines = out.getvalue().splitlines()
    assert len(lines) == 6                                   # 3 periods × 2 vehicles
    assert all(line == "Leader Drive g_x None (('drive', ()),)" for line in lines[0::2])
    assert lines[1] == "Follower Follow f_x Vid(1) ()"       # forks and unfolds first
    assert lines[3] == lines[5] == "Follower Follow f_x Vid(1) (('keep_dist', ()),)"
