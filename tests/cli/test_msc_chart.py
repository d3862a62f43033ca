"""Message sequence charts a user can read: lifelines named as the scenario
names the vehicles (every one, the silent leader too), labels in π terms, a
legend and a time axis read back from the drawn figure, pages instead of one
endless image, a time window, and a Mermaid export."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from PIL import Image

from picc.can.msc import MscEvent, render_mermaid, render_png, rows
from tests.cli.conftest import picc

NAMES = {1: "L", 2: "F1", 6: "J1"}


def test_labels_read_in_pi_terms_with_the_scenario_names() -> None:
    events = [MscEvent(0.0, "bcast", 6, None, "<c6.1>"),
              MscEvent(0.1, "offer", 2, 6, "#0 c6.1<c2.1>"),
              MscEvent(0.2, "taken", 6, 2, "#0"),
              MscEvent(0.3, "offer", 2, 6, "#1 c2.1<V2>"),
              MscEvent(0.4, "taken", 6, 2, "#7")]                 # no such offer
    got = [(r.kind, r.src, r.dsts, r.text) for r in rows(events, [1, 2, 6], NAMES)]
    assert got == [
        ("bcast", 6, (1, 2), "'b<J1.c1>"),
        ("offer", 2, (6,), "'J1.c1<F1.c1>"),          # on J1's first fresh name, from F1 to J1
        ("taken", 6, (2,), "took 'J1.c1<F1.c1>"),
        ("offer", 2, (6,), "'F1.c1<F1>"),
        ("taken", 6, (2,), "took offer #7"),
    ]
    # without names, addresses
    assert rows(events[:2], [1, 2, 6])[1].text == "'c6.1<c2.1>"


def _many(n: int) -> list[MscEvent]:
    return [MscEvent(0.1 * k, "offer", 2, 6, f"#{k} c6.1<V2>") for k in range(n)]


def test_png_pages_lifelines_legend_and_time_axis(tmp_path: Path) -> None:
    out = tmp_path / "msc.png"
    chart = render_png(_many(130), str(out), vehicles=[1, 2, 6], names=NAMES,
                       rows_per_page=50)
    assert chart.files == tuple(str(tmp_path / f"msc-{k}.png") for k in (1, 2, 3))
    assert chart.lifelines == ("L", "F1", "J1")        # L sent nothing and still has one
    assert chart.legend == ("offer: 'x<y> from sender to receiver (acknowledged, resent if lost)",)
    assert chart.time_axis.startswith("time [s]")
    assert chart.rows == 130
    heights = [Image.open(f).size[1] for f in chart.files]
    assert max(heights) < 2000 and heights[2] < heights[0]    # the last page holds 30 rows


def test_one_page_keeps_the_given_name_and_legend_lists_every_kind(tmp_path: Path) -> None:
    events = [MscEvent(0.0, "bcast", 6, None, "<c6.1>"), MscEvent(0.1, "offer", 2, 6, "#0 c6.1"),
              MscEvent(0.2, "taken", 6, 2, "#0")]
    chart = render_png(events, str(tmp_path / "one.png"), names=NAMES)
    assert chart.files == (str(tmp_path / "one.png"),)
    assert [t.split(" ")[0] for t in chart.legend] == ["broadcast", "offer:", "taken:"]
    assert chart.lifelines == ("F1", "J1")             # no run: the vehicles seen


def test_mermaid_export() -> None:
    events = [MscEvent(0.0, "bcast", 6, None, "<c6.1>"), MscEvent(0.1, "offer", 2, 6, "#0 c6.1"),
              MscEvent(0.2, "taken", 6, 2, "#0"), MscEvent(0.3, "note", 2, None, "a;b#c")]
    text = render_mermaid(events, [1, 2, 6], NAMES, title="run")
    lines = text.splitlines()
    assert lines[:5] == ["sequenceDiagram", "    title run", "    participant vL as L",
                         "    participant vF1 as F1", "    participant vJ1 as J1"]
    assert "    vJ1-)vL: 0.000 s 'b<J1.c1>" in lines and "    vJ1-)vF1: 0.000 s 'b<J1.c1>" in lines
    assert "    vF1->>vJ1: 0.100 s 'J1.c1" in lines
    assert "    vJ1-->>vF1: 0.200 s took 'J1.c1" in lines
    assert "    Note over vF1: 0.300 s a#59;b#35;c" in lines


def test_picc_can_msc_on_a_run(homogeneous_run: Path, picc_env: dict[str, str],
                               tmp_path: Path) -> None:
    vehicles = json.loads((homogeneous_run / "summary.json").read_text())["per_vehicle"]
    run = picc(["can", "msc", str(homogeneous_run / "can.log"), "--to", "0.25",
                "--png", str(tmp_path / "m.png"), "--mermaid", str(tmp_path / "m.mmd")],
               picc_env)
    assert run.returncode == 0, run.stderr
    header = run.stdout.splitlines()[0].split()
    assert header[2:] == [v["name"] for v in vehicles]          # every vehicle, named
    times = [float(ln.split()[0]) for ln in run.stdout.splitlines()[1:]]
    assert times and max(times) <= 0.25
    assert "offer 'J1.c1<F1.c1>" in run.stdout                  # F1 answers J1's broadcast
    assert (tmp_path / "m.png").exists()
    mmd = (tmp_path / "m.mmd").read_text()
    assert mmd.count("participant ") == len(vehicles)
    assert re.search(r"vF1->>vJ1: 0\.\d+ s 'J1\.c1<F1\.c1>", mmd)
    assert "    title homogeneous: π messages (can.log)\n" in mmd     # the scenario's name


@pytest.mark.parametrize("content, code", [("{}", "E0513"), ("not json", "E0513")])
def test_a_bad_run_summary_is_an_error(homogeneous_run: Path, picc_env: dict[str, str],
                                       tmp_path: Path, content: str, code: str) -> None:
    bad = tmp_path / "summary.json"
    bad.write_text(content)
    run = picc(["can", "msc", str(homogeneous_run / "can.log"), "--run", str(bad)], picc_env)
    assert run.returncode == 1 and f"error[{code}]" in run.stderr and "Traceback" not in run.stderr
    missing = picc(["can", "msc", str(homogeneous_run / "can.log"), "--run",
                    str(tmp_path / "none.json")], picc_env)
    assert missing.returncode == 2 and "error[F0001]" in missing.stderr
