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
