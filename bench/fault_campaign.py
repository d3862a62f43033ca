"""The fault campaign: a platoon-join scenario over many seeds under frame loss,
corruption and a vehicle that goes silent, with the joins' outcomes.

    .venv/bin/python bench/fault_campaign.py [--scenario TOML] [--seeds N]
        [--configs loss10,loss30,loss50,corrupt,silent] [--json FILE]

Defaults: the paper's homogeneous experiment (examples/platoon/homogeneous.toml,
the paper's protocol) and 200 seeds per configuration.  Each configuration
adds to the scenario, per seed:

* ``loss10`` / ``loss30`` / ``loss50``: that share of CAN frames lost;
* ``corrupt``: 10 % of frames with one bit flipped (the CRC catches them);
* ``silent``: one follower or joiner, drawn per seed, goes silent (its radio
  stops for good) at a time drawn uniformly in [0, 20] s.

For each configuration it prints the joins completed (and their share) /
aborted / unfinished (over all runs), the runs with a collision and the collisions, the smallest
gap seen in any run and the median of the runs' smallest gaps, and the median
and the largest time to settle (the time the last join of a run completed or aborted; a run
with an unfinished join has not settled).  The seed of a run is its number:
the same command gives the same table.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import report
from picc.sim.loop import run
from picc.sim.prepare import prepare

CONFIGS = {
    "loss10": '[can]\nfaults = [{ kind = "loss", probability = 0.1 }]\n',
    "loss30": '[can]\nfaults = [{ kind = "loss", probability = 0.3 }]\n',
    "loss50": '[can]\nfaults = [{ kind = "loss", probability = 0.5 }]\n',
    "corrupt": '[can]\nfaults = [{ kind = "corrupt", probability = 0.1 }]\n',
    "silent": "",
}
SILENT_BY_S = 20.0


def _scenario_text(base: str, spec: str, config: str, seed: int, names: list[str]) -> str:
    text = base.replace('spec = "', f'spec = "{spec}" #', 1) if spec else base
    extra = CONFIGS[config]
    if config == "silent":
        rng = random.Random(seed)
        who = rng.choice([n for n in names if n[0] in "FJ"])
        extra = (f'[[events]]\nt_s = {rng.uniform(0.0, SILENT_BY_S):.2f}\nvehicle = "{who}"\n'
                 'kind = "silent"\n')
    return text + "\n" + extra


def _settle(s: dict[str, Any]) -> float | None:
    ends = []
    for j in s["per_join"]:
        if j["status"] == "completed":
            ends.append(j["phases"]["total_s"])
        elif j["status"] == "aborted":
            ends.append(j.get("aborted_at_s") or j.get("requested_at_s") or 0.0)
        else:
            return None
    return max(ends) if ends else 0.0


def campaign(scenario: Path, config: str, seeds: int, tmp: Path) -> dict[str, Any]:
    base = scenario.read_text(encoding="utf-8")
    spec_line = next(line for line in base.splitlines() if line.strip().startswith("spec"))
    spec_rel = spec_line.split("=", 1)[1].split("#")[0].strip().strip('"')
    spec = str((scenario.parent / spec_rel).resolve())
    names = [line.split("=", 1)[1].strip().strip('"') for line in base.splitlines()
             if line.strip().startswith("name") and "=" in line][1:]
    out = {"config": config, "runs": 0, "completed": 0, "aborted": 0, "unfinished": 0,
           "runs_with_collision": 0, "collisions": 0, "min_gap_m": None,
           "median_min_gap_m": None, "median_settle_s": None, "max_settle_s": None,
           "settled_runs": 0, "completed_pct": None, "wall_s": 0.0}
    gaps: list[float] = []
    settles: list[float] = []
    ctl = None
    t0 = time.perf_counter()
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=seeds, desc=f"{scenario.name} {config}", unit="run", leave=False)
    for seed in range(seeds):
        path = tmp / f"{config}-{seed}.toml"
        path.write_text(_scenario_text(base, spec, config, seed, names), encoding="utf-8")
        diags = Diagnostics()
        sources = SourceMap()
        prepared = prepare(str(path), diags, sources)
        if prepared is None:
            sys.exit(render_all(diags, sources))
        sc, ctl_now = prepared
        ctl = ctl or ctl_now
        s = report.summary(run(sc, ctl, seed=seed))
        out["runs"] += 1
        for k in ("completed", "aborted", "unfinished"):
            out[k] += s["joins"][k]
        out["collisions"] += s["collisions"]
        out["runs_with_collision"] += s["collisions"] > 0
        if s["min_gap_m"] is not None:
            gaps.append(s["min_gap_m"])
        settle = _settle(s)
        if settle is not None:
            settles.append(settle)
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    if gaps:
        out["min_gap_m"] = round(min(gaps), 2)
        out["median_min_gap_m"] = round(statistics.median(gaps), 2)
    out["settled_runs"] = len(settles)
    if settles:
        out["median_settle_s"] = round(statistics.median(settles), 1)
        out["max_settle_s"] = round(max(settles), 1)
    joins = out["completed"] + out["aborted"] + out["unfinished"]
    if joins:
        out["completed_pct"] = round(100.0 * out["completed"] / joins, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "examples/platoon/homogeneous.toml")
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--json", type=Path, help="also write the table as JSON")
    args = ap.parse_args(argv)
    configs = [c for c in args.configs.split(",") if c]
    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        ap.error(f"unknown configuration {', '.join(bad)} (known: {', '.join(CONFIGS)})")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for c in configs:
            row = campaign(args.scenario, c, args.seeds, Path(tmp))
            rows.append(row)
            print(f"{args.scenario.name} {c:8s} runs {row['runs']:4d}  joins completed "
                  f"{row['completed']:4d} ({row['completed_pct']} %) aborted "
                  f"{row['aborted']:4d} unfinished "
                  f"{row['unfinished']:4d}  collisions {row['collisions']:3d} "
                  f"(in {row['runs_with_collision']} runs)  min gap {row['min_gap_m']} m "
                  f"(median {row['median_min_gap_m']} m)  settle median "
                  f"{row['median_settle_s']} s, slowest {row['max_settle_s']} s, over "
                  f"{row['settled_runs']} settled runs  "
                  f"[{row['wall_s']} s]", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
