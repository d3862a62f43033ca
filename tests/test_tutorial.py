"""docs/tutorial.md, run as a reader would: every file it shows is written and
every command it shows is run, in order, in an empty folder, and each
command's output (stdout and stderr as a terminal shows them) must be what
the page shows.

The page's conventions, read here:

* ``<!-- file: NAME -->`` before a fenced block writes the block to NAME;
  ``<!-- file: NAME, append -->`` adds it at the end; ``<!-- file: NAME,
  from: TEXT -->`` replaces NAME from its first line starting with TEXT to
  the end.  Every ``pi`` and ``toml`` block must carry one (none goes untried).
* A ``console`` block holds ``$ command`` lines, each followed by its output.
  ``...`` on a line of its own stands for any number of lines, inside a line
  for any text.  A command must exit 0, or with N after ``<!-- exit: N -->``.
* ``sh`` blocks are the README's set-up, which CI runs itself.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "tutorial.md"
MARK = re.compile(r"<!--\s*(file|exit):\s*(.*?)\s*-->")


def steps(text: str) -> list[tuple]:
    """``("file", name, how, text)`` and ``("run", command, expected, status)``
    in the page's order."""
    out: list[tuple] = []
    lines = text.splitlines()
    target: tuple[str, str] | None = None
    status = 0
    k = 0
    while k < len(lines):
        line = lines[k]
        m = MARK.fullmatch(line.strip())
        if m and m.group(1) == "file":
            name, _, how = m.group(2).partition(",")
            target = (name.strip(), how.strip())
        elif m:
            status = int(m.group(2))
        elif line.startswith("```") and len(line) > 3:
            info = line[3:].strip()
            end = lines.index("```", k + 1)
            body = lines[k + 1:end]
            if info in ("pi", "toml"):
                assert target is not None, f"docs/tutorial.md:{k + 1}: a {info} block with no file"
                out.append(("file", target[0], target[1], "\n".join(body) + "\n"))
            elif info == "console":
                for cmd, expected in _commands(body):
                    out.append(("run", cmd, expected, status))
            else:
                assert info == "sh", f"docs/tutorial.md:{k + 1}: a block the test cannot run"
            target, status = None, 0
            k = end
        k += 1
    return out


def _commands(body: list[str]) -> list[tuple[str, list[str]]]:
    cmds: list[tuple[str, list[str]]] = []
    for line in body:
        if line.startswith("$ "):
            cmds.append((line[2:], []))
        else:
            assert cmds, f"output before any command: {line!r}"
            cmds[-1][1].append(line)
    return cmds


def matches(expected: list[str], actual: str) -> bool:
    pattern = ""
    for line in expected:
        line = line.rstrip()
        if line == "...":
            pattern += r"(?:[^\n]*\n)*?"
        else:
            pattern += ".*".join(re.escape(part) for part in line.split("...")) + r"\n"
    text = "".join(x.rstrip() + "\n" for x in actual.splitlines())
    return re.fullmatch(pattern, text) is not None


def _write(folder: Path, name: str, how: str, text: str) -> None:
    path = folder / name
    if how == "append":
        text = path.read_text(encoding="utf-8") + text
    elif how.startswith("from:"):
        start = how.removeprefix("from:").strip()
        old = path.read_text(encoding="utf-8").splitlines(keepends=True)
        cut = next(i for i, x in enumerate(old) if x.startswith(start))
        text = "".join(old[:cut]) + text
    else:
        assert how == "", how
    path.write_text(text, encoding="utf-8")


def test_the_matcher_is_strict_where_the_page_is() -> None:
    assert matches(["a", "...", "d"], "a\nb\nc\nd\n") and matches(["a", "...", "b"], "a\nb\n")
    assert matches(["x ... y"], "x 1.5 s y") and not matches(["x ... y"], "x 1\ny")
    assert not matches(["a"], "a\nb\n") and not matches([], "something\n") and matches([], "")


def test_every_command_and_file_of_the_tutorial(tmp_path: Path) -> None:
    if shutil.which("dot") is None:
        pytest.skip("the tutorial draws with Graphviz (apt-get install graphviz)")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "picc"            # `picc` is this interpreter's picc, this checkout's
    wrapper.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m picc "$@"\n')
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IXUSR)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1",
               PICC_CACHE_DIR=str(tmp_path / "cache"))
    home = tmp_path / "work"
    home.mkdir()
    cwd = home
    where = tmp_path / "cwd"
    done = steps(DOC.read_text(encoding="utf-8"))
    assert sum(s[0] == "run" for s in done) >= 10 and sum(s[0] == "file" for s in done) >= 4
    for step in done:
        if step[0] == "file":
            _write(cwd, *step[1:])
            continue
        _, cmd, expected, status = step
        proc = subprocess.run(["bash", "-c", f'{cmd}\nrc=$?\npwd > "{where}"\nexit $rc'],
                              cwd=cwd, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=300, check=False)
        assert proc.returncode == status, f"$ {cmd}\n{proc.stdout}"
        assert matches(expected, proc.stdout), f"$ {cmd}\n--- shown:\n" + "\n".join(expected) \
            + f"\n--- printed:\n{proc.stdout}"
        cwd = Path(where.read_text().strip())
    assert cwd == home / "ramp"
    _the_pictures_and_the_figures_the_page_names(cwd)


def _the_pictures_and_the_figures_the_page_names(folder: Path) -> None:
    for png in ("out/gap_speed.png", "out/lateral.png", "ramp-graphs/HostHA.automaton.png"):
        assert (folder / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    for name in re.findall(r"\]\((img/[^)]+)\)", DOC.read_text(encoding="utf-8")):
        assert (ROOT / "docs" / name).is_file(), name
    # the prose under "The plots" reads these from the run
    rows = list(csv.DictReader((folder / "out/trace.csv").open(encoding="utf-8")))
    first = {}
    for r in rows:
        first.setdefault((r["vehicle"], r["mode"]), float(r["time_s"]))
    assert first[("H", "OpenGap")] == 0.9 and first[("H", "Behind")] == 9.6
    assert first[("M", "Merge")] == 9.8 and 14.0 <= first[("M", "Cruise")] <= 15.0
    host = [r for r in rows if r["vehicle"] == "H"]
    assert round(min(float(r["speed_m_s"]) for r in host), 1) == 22.8
    seen = next(r for r in host if r["gap_m"] not in ("", "nan"))
    assert float(seen["time_s"]) == 12.0 and round(float(seen["gap_m"]), 1) == 9.8
    _every_mode_has_its_own_colour(folder / "ramp.toml")


def _every_mode_has_its_own_colour(scenario: Path) -> None:
    from picc.diagnostics import Diagnostics, SourceMap
    from picc.sim.loop import run
    from picc.sim.plots import mode_colours
    from picc.sim.prepare import prepare

    prepared = prepare(str(scenario), Diagnostics(), SourceMap())
    assert prepared is not None
    colours = mode_colours(run(*prepared))
    assert set(colours) == {"Cruise", "OpenGap", "Behind", "Ramp", "Merge"}
    assert len(set(colours.values())) == len(colours)
