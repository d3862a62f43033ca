"""What authenticated frames and a broadcast flood cost on the homogeneous
experiment (examples/platoon/homogeneous.toml, 60 s simulated).

Configurations, each run ``--runs`` times (median of the loop's wall time,
``Result.loop_s``; the compiled controllers come from the cache, so set-up is
not in it):

1. plain: security off, no attack (the reference);
2. secured: ``[can] security = "hmac-sha256"``;
3. secured + flood: and a 500 frames/s broadcast flood from made-up
   addresses (``[[can.attacks]] kind = "flood"``);
4. plain + flood, over the first ``--off-s`` seconds only (security off, the
   flood reaches the controllers: this is the slowdown authentication removes).

Printed: joins completed, collisions, the busiest 100 ms window's bus load,
median frame latency, frames refused, and the loop time with its ratio to
(1) — measured in this one run.  The machine is shared: run it on a quiet
moment and read the ratios, not the seconds.

    .venv/bin/python bench/bench_security.py
    .venv/bin/python bench/bench_security.py --runs 5 --rate 500
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all  # noqa: E402
from picc.sim import report  # noqa: E402
from picc.sim.loop import run  # noqa: E402
from picc.sim.prepare import prepare  # noqa: E402

HOMOGENEOUS = ROOT / "examples/platoon/homogeneous.toml"


def scenario(folder: Path, name: str, can: str, duration: float | None = None) -> Path:
    text = HOMOGENEOUS.read_text(encoding="utf-8").replace(
        'spec = "platoon.pi"', f'spec = "{ROOT / "examples/platoon/platoon.pi"}"')
    if duration is not None:
        text = text.replace("duration_s = 60.0", f"duration_s = {duration}")
    path = folder / f"{name}.toml"
    path.write_text(text + "\n[can]\n" + can, encoding="utf-8")
    return path


def measure(path: Path, runs: int) -> tuple[float, dict]:
    diags = Diagnostics()
    sources = SourceMap()
    got = prepare(str(path), diags, sources)
    if got is None:
        sys.exit(render_all(diags.items, sources))
    sc, ctl = got
    times, s = [], {}
    for _ in range(runs):
        r = run(sc, ctl)
        times.append(r.loop_s)
        s = report.summary(r)
    return statistics.median(times), s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rate", type=float, default=500.0, help="flood frames per second")
    ap.add_argument("--off-s", type=float, default=4.0,
                    help="simulated seconds of the unauthenticated flood run")
    args = ap.parse_args()
    flood = f'[[can.attacks]]\nkind = "flood"\nrate_hz = {args.rate}\n'
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        os.environ.setdefault("PICC_CACHE_DIR", str(folder / "cache"))
        configs = [
            ("plain", scenario(folder, "plain", ""), 60.0),
            ("secured", scenario(folder, "secured", 'security = "hmac-sha256"\n'), 60.0),
            ("secured + flood", scenario(folder, "sflood", 'security = "hmac-sha256"\n' + flood),
             60.0),
            (f"plain + flood ({args.off_s:g} s)", scenario(folder, "pflood", flood, args.off_s),
             args.off_s),
        ]
        measure(configs[0][1], 1)           # warm: compile into the cache, JIT
        rows = []
        for name, path, sim_s in configs:
            t, s = measure(path, args.runs if sim_s >= 60 else 1)
            rows.append((name, t, sim_s, s))
    base = rows[0][1] / rows[0][2]
    print(f"homogeneous experiment, flood {args.rate:g} frames/s, median of {args.runs} runs")
    print(f"{'configuration':<26}{'joins':>6}{'coll':>5}{'max load':>10}{'latency':>10}"
          f"{'refused':>9}{'loop s':>9}{'per sim s':>11}{'ratio':>7}")
    for name, t, sim_s, s in rows:
        c, sec = s["can"], s["security"]
        print(f"{name:<26}{s['joins']['completed']:>4}/4{s['collisions']:>5}"
              f"{100 * c['max_bus_load']:>9.2f}%{1000 * c['latency_median_s']:>8.2f}ms"
              f"{sum(sec['rejected'].values()):>9}{t:>9.2f}{t / sim_s:>11.4f}"
              f"{t / sim_s / base:>7.2f}")


if __name__ == "__main__":
    main()
