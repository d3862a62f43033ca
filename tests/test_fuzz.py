"""Fuzzing the readers of user input (issue 16): the front end, the scenario
reader and the CAN log reader, on mutated and random input.  Each example
must end in diagnostics or a result — no exception, no hang (each is
bounded in time) — and every diagnostic's line must be a line of its file.
Bounded to a few tens of seconds in all."""

from __future__ import annotations

import time
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picc.can.logs import LogError, read_candump
from picc.diagnostics import Diagnostics, SourceMap, render, split_lines
from picc.driver import check_file
from picc.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SPEC = (ROOT / "examples/platoon/platoon.pi").read_text(encoding="utf-8")
SCENARIO = (ROOT / "examples/platoon/homogeneous.toml").read_text(encoding="utf-8")
LOG = "".join(f"({i * 0.01:.6f}) v2v0 {0x0C41FF00 + i % 9:08X}#{i:02X}0102030405 R\n"
              for i in range(20))
SECONDS = 10.0         # for one example: a hang would be far longer
SEPARATORS = ["\n", "\r\n", "\r", "\f", "\v", "\x1c", "\x85", "\u2028", "\u2029", "\t", " "]


def mutated(text: str) -> st.SearchStrategy[str]:
    """``text`` with a few slices deleted, duplicated or replaced by junk."""
    junk = st.lists(st.sampled_from(list("{}()[]=.,'\"#<>|+!:-0123456789aZ_ ") + SEPARATORS),
                    max_size=12).map("".join)

    def apply(edits: list[tuple[int, int, int, str]]) -> str:
        out = text
        for kind, at, length, j in edits:
            at %= max(len(out), 1)
            end = min(len(out), at + length)
            if kind == 0:
                out = out[:at] + out[end:]
            elif kind == 1:
                out = out[:end] + out[at:end] + out[end:]
            else:
                out = out[:at] + j + out[end:]
        return out
    edit = st.tuples(st.integers(0, 2), st.integers(0, 10**6), st.integers(0, 40), junk)
    return st.lists(edit, min_size=1, max_size=6).map(apply)


def _inside(text: str, diags: Diagnostics, sources: SourceMap, path: str) -> None:
    n = max(len(split_lines(text)), 1)
    for d in diags:
        render(d, sources)                       # renders without raising
        if d.span.path == path:
            assert 1 <= d.span.line <= n, (d, n)
            assert d.span.column >= 1, d


def _timed(fn, *args):  # type: ignore[no-untyped-def]
    start = time.monotonic()
    out = fn(*args)
    assert time.monotonic() - start < SECONDS
    return out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(mutated(SPEC), st.text(max_size=300)))
def test_front_end(tmp_path_factory, text: str) -> None:     # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("fuzz") / "f.pi"
    path.write_text(text, encoding="utf-8", newline="")
    checked = _timed(check_file, str(path))
    _inside(text, checked.diags, checked.sources, str(path))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(mutated(SCENARIO), st.text(max_size=300)))
def test_scenario_reader(tmp_path_factory, text: str) -> None:   # type: ignore[no-untyped-def]
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "platoon.pi").write_text(SPEC, encoding="utf-8")
    path = folder / "s.toml"
    path.write_text(text, encoding="utf-8", newline="")
    diags, sources = Diagnostics(), SourceMap()
    _timed(load_scenario, str(path), diags, sources)
    _inside(text, diags, sources, str(path))


@settings(max_examples=300, deadline=None)
@given(st.one_of(mutated(LOG), st.text(max_size=200)))
def test_log_reader(text: str) -> None:
    try:
        frames = _timed(read_candump, text)
    except LogError as e:
        assert 1 <= e.line <= max(len(split_lines(text)), 1), (e, text)
        assert e.column >= 1
        return
    for m in frames:
        assert len(m.data) <= (64 if m.is_fd else 8)
