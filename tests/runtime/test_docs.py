"""The usage example of docs/runtime.md runs as written."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_usage_example_runs(monkeypatch):
    text = (ROOT / "docs" / "runtime.md").read_text()
    start = text.index("## Usage")
    block = text[start:].split("```python\n", 1)[1].split("```", 1)[0]
    out = io.StringIO()
    monkeypatch.chdir(ROOT)
    with contextlib.redirect_stdout(out):
        exec(compile(block, "docs/runtime.md", "exec"), {})  # noqa: S102 - our own docs
    printed = out.getvalue()
    assert "V2 Follower/Ident.1 @20 send c2.1 -> V3 <V2>" in printed
    assert "role Follower" in printed
    assert printed.rstrip().endswith("LawCall(law='f_x', target=Vid(3), args=(Vid(3),))")
