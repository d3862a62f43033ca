"""The heterogeneous experiment on SUMO and on the bundled plant, side by side.

    .venv/bin/python bench/bench_sumo.py [--repeat N] [--duration S] [--json]

Runs examples/platoon/heterogeneous.toml (nine vehicles, everything in the
loop: generated controllers over the CAN SimBus, join rule, PID and MPC laws,
sensors, metrics) ``--repeat`` times on each plant, alternating, and prints per
plant the median wall and CPU time, the real-time factor (simulated time /
median wall time, set-up included as ``picc simulate`` reports it; and on
CPU time, which other work on a shared machine does not inflate), the
set-up (for SUMO: netconvert, loading the network, inserting the vehicles),
the time spent inside the plant's ``advance`` (RK4 kernel or libsumo steps
and read-back), and what the run found (joins, collisions, least gap), then
the ratio of the two real-time factors.  Needs the sumo extra
(``.venv/bin/pip install -e '.[sumo]'``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import plant, report, sumo
from picc.sim.loop import run
from picc.sim.prepare import prepare

PLANTS = ("bicycle", "sumo")


class _Timed:
    """Wraps a plant and adds up the time its ``advance`` takes."""

    def __init__(self, inner: Any, clock: list[float]) -> None:
        self.inner, self.clock = inner, clock

    def advance(self, *a: Any, **kw: Any) -> Any:
        t0 = time.perf_counter()
        out = self.inner.advance(*a, **kw)
        self.clock[0] += time.perf_counter() - t0
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    why = sumo.available()
    if why is not None:
        print(f"bench_sumo: {why}", file=sys.stderr)
        return 1
    diags, sources = Diagnostics(), SourceMap()
    prepared = prepare(str(ROOT / "examples/platoon/heterogeneous.toml"), diags, sources)
    if prepared is None:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 1
    sc, ctl = prepared
    make = plant.make
    clock = [0.0]
    plant.make = lambda *a, **kw: _Timed(make(*a, **kw), clock)  # type: ignore[assignment]
    rows: dict[str, dict[str, list[float]]] = {p: {"wall": [], "cpu": [], "setup": [],
                                                   "plant": []} for p in PLANTS}
    found: dict[str, dict[str, Any]] = {}
    run(replace(sc, plant="sumo"), ctl, duration_s=1.0)        # warm: kernels, libsumo
    for _ in range(args.repeat):
        for p in PLANTS:
            clock[0] = 0.0
            c0 = time.process_time()
            r = run(replace(sc, plant=p), ctl, duration_s=args.duration)
            rows[p]["cpu"].append(time.process_time() - c0)
            rows[p]["wall"].append(r.wall_time_s)
            rows[p]["setup"].append(r.setup_s)
            rows[p]["plant"].append(clock[0])
            s = report.summary(r)
            found[p] = {"joins_completed": s["joins"]["completed"],
                        "collisions": s["collisions"], "min_gap_m": s["min_gap_m"],
                        "join_total_s": [j["phases"]["total_s"] for j in s["per_join"]]}
    plant.make = make  # type: ignore[assignment]
    out: dict[str, Any] = {"scenario": sc.name, "simulated_s": args.duration,
                           "repeat": args.repeat, "plants": {}}
    for p in PLANTS:
        med = {k: statistics.median(v) for k, v in rows[p].items()}
        out["plants"][p] = {"wall_s": round(med["wall"], 3), "cpu_s": round(med["cpu"], 3),
                            "setup_s": round(med["setup"], 3),
                            "in_plant_s": round(med["plant"], 3),
                            "real_time_factor": round(args.duration / med["wall"], 1),
                            "real_time_factor_cpu": round(args.duration / med["cpu"], 1),
                            **found[p]}
    b, s_ = out["plants"]["bicycle"], out["plants"]["sumo"]
    out["rtf_ratio_bicycle_over_sumo"] = round(b["real_time_factor"] / s_["real_time_factor"], 2)
    out["rtf_cpu_ratio_bicycle_over_sumo"] = round(
        b["real_time_factor_cpu"] / s_["real_time_factor_cpu"], 2)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{sc.name}, {args.duration:g} s simulated, medians of {args.repeat} runs each")
    print(f"{'plant':<8} {'wall s':>7} {'cpu s':>7} {'setup s':>8} {'in plant s':>10} "
          f"{'RTF':>7} {'RTF cpu':>8}  joins  collisions  min gap m  join done at s")
    for p in PLANTS:
        f = out["plants"][p]
        print(f"{p:<8} {f['wall_s']:>7.3f} {f['cpu_s']:>7.3f} {f['setup_s']:>8.3f} "
              f"{f['in_plant_s']:>10.3f} {f['real_time_factor']:>6.1f}x "
              f"{f['real_time_factor_cpu']:>7.1f}x  {f['joins_completed']:>5}  "
              f"{f['collisions']:>10}  {f['min_gap_m']:>9}  {f['join_total_s']}")
    print(f"real-time factor, bundled / SUMO: {out['rtf_ratio_bicycle_over_sumo']:g} on wall "
          f"time, {out['rtf_cpu_ratio_bicycle_over_sumo']:g} on CPU time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
