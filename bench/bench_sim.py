"""Simulator benchmark: real-time factor and vehicle-updates per second.

    .venv/bin/python bench/bench_sim.py [--quick] [--repeat N]

1. the heterogeneous experiment (examples/platoon/heterogeneous.toml) with
   everything in the loop: generated controllers, CAN SimBus, join rule,
   PID + MPC laws, sensors, metrics, RK4 plant;
2. fleets of 10, 100 and 1,000 vehicles: platoons of six (leader + five
   followers) each with four joiners alongside, one bus per platoon (a V2V
   cell; radio range 300 m, platoons 1 km apart), so deliveries grow with the
   fleet, not with its square;
3. highway-env (if it is installed in /tmp/hwenv, a separate virtualenv):
   highway-v0 with the same number of vehicles and 10 ms simulation steps
   (the same number of steps for 10 vehicles; at most 20,000 vehicle-updates
   for larger fleets, which it runs at a few hundred per second), and the
   ratio of the two rates.

A vehicle update is one vehicle advanced by one plant step (10 ms).  The cost
per vehicle-period is wall time / (vehicles × control periods).  Figures are
the best of ``--repeat`` runs (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim.loop import run
from picc.sim.prepare import prepare

HWENV_PY = Path("/tmp/hwenv/bin/python")


def fleet_toml(n: int, spec: str) -> str:
    groups = max(1, n // 10)
    out = [f'[scenario]\nname = "fleet{n}"\nspec = "{spec}"\nduration_s = 10.0\nseed = 1\n',
           "[road]\nlanes = 2\n", "[radio]\nrange_m = 300.0\nbeacon_period_s = 0.01\n",
           ('[defaults]\ncar = "prius"\nlaws = { g_x = "cruise", f_x = "pid", g_y = "lane", '
            'f_y = "lane" }\n')]
    for g in range(groups):
        out.append(f"[[platoons]]\nname = \"p{g}\"\ns_m = {200.0 + 1000.0 * g}\nspeed_m_s = 25.0\n"
                   f"size = 6\nspacing_m = 10.0\njoiners = 4\ngroup = {g}\n")
    return "\n".join(out)


def _prepare(path: str):
    diags = Diagnostics()
    sources = SourceMap()
    out = prepare(path, diags, sources)
    if out is None:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
        raise SystemExit(1)
    return out


def bench(path: str, duration: float, repeat: int) -> dict[str, float]:
    sc, ctl = _prepare(path)
    best = None
    cpus = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        c0 = time.process_time()
        r = run(sc, ctl, duration_s=duration)
        cpus.append(time.process_time() - c0)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, r)
    assert best is not None
    wall, r = best
    cpu = statistics.median(cpus)
    n = len(sc.vehicles)
    done = sum(1 for j in r.joins if j.completed)
    return {"vehicles": n, "sim_s": r.sim_time_s, "wall_s": wall,
            "rtf": r.sim_time_s / wall, "cpu_s": cpu, "rtf_cpu": r.sim_time_s / cpu,
            "updates_per_s": n * r.plant_steps / wall,
            "us_per_vehicle_period": 1e6 * wall / (n * r.control_periods),
            "plant_steps": r.plant_steps, "joins": f"{done}/{len(r.joins)}",
            "setup_s": r.setup_s,
            "frames": sum(b.frames for b in r.bus_stats)}


COLD_SCRIPT = r'''
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.loop import run
from picc.sim.prepare import prepare
sc, ctl = prepare("examples/platoon/heterogeneous.toml", Diagnostics(), SourceMap())
run(sc, ctl, duration_s=1.0)
print(time.perf_counter() - t0)
'''


def cold_start() -> float:
    """Seconds for a new process to import, prepare and run 1 s of the experiment."""
    out = subprocess.run([sys.executable, "-c", COLD_SCRIPT, str(ROOT)], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    return float(out.stdout.strip().splitlines()[-1])


HW_SCRIPT = r'''
import json, sys, time, warnings
warnings.filterwarnings("ignore")
import gymnasium as gym, highway_env  # noqa: F401
n, steps = int(sys.argv[1]), int(sys.argv[2])
env = gym.make("highway-v0", render_mode=None, config={
    "vehicles_count": n - 1, "controlled_vehicles": 1, "lanes_count": 2,
    "simulation_frequency": 100, "policy_frequency": 20, "duration": 10 ** 6,
    "offscreen_rendering": True})
env.reset(seed=1)
per = 100 // 20
t0 = time.perf_counter()
for _ in range(steps // per):
    env.step(1)            # IDLE: one policy step = 5 simulation steps of 10 ms
wall = time.perf_counter() - t0
m = len(env.unwrapped.road.vehicles)
print(json.dumps({"vehicles": m, "wall_s": wall, "updates_per_s": m * steps / wall}))
'''


def highway_env(n: int, steps: int) -> dict[str, float] | None:
    if not HWENV_PY.exists():
        return None
    try:
        out = subprocess.run([str(HWENV_PY), "-c", HW_SCRIPT, str(n), str(steps)],
                             capture_output=True, text=True, timeout=900, check=True)
    except (subprocess.SubprocessError, OSError) as e:
        print(f"  highway-env failed: {e}", file=sys.stderr)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, no 1,000-vehicle fleet")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-highway-env", action="store_true", help="skip the comparison")
    args = ap.parse_args()
    os.chdir(ROOT)
    print(f"picc simulator benchmark (best of {args.repeat})")
    dur = 20.0 if args.quick else 60.0
    cold = cold_start()
    print(f"cold start (new process: import, spec from the cache, numba kernels from their "
          f"cache, a 1 s run): {cold:.2f} s")
    h = bench("examples/platoon/heterogeneous.toml", dur, args.repeat)
    print(f"heterogeneous experiment, everything in the loop: {h['vehicles']} vehicles, "
          f"{h['sim_s']:g} s simulated in {h['wall_s']:.3f} s wall (best), {h['cpu_s']:.3f} s CPU "
          f"(median): real-time factor {h['rtf']:.1f}x wall, {h['rtf_cpu']:.1f}x CPU "
          f"(target 100x), {h['updates_per_s']:,.0f} vehicle-updates/s, "
          f"{h['us_per_vehicle_period']:.1f} µs per vehicle-period, joins {h['joins']}, "
          f"{h['frames']} CAN frames")
    spec = str(ROOT / "examples/platoon/platoon.pi")
    sizes = (10, 100) if args.quick else (10, 100, 1000)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = os.path.join(tmp, f"fleet{n}.toml")
            Path(path).write_text(fleet_toml(n, spec), encoding="utf-8")
            f = bench(path, 10.0, 1 if n >= 1000 else args.repeat)
            rows.append(f)
    print(f"{'vehicles':>9} {'sim s':>6} {'wall s':>8} {'setup s':>8} {'RTF':>8} {'veh-updates/s':>14} "
          f"{'µs/veh-period':>14} {'joins':>8} {'frames':>7} {'highway-env upd/s':>18} {'ratio':>6}")
    hw_any = False
    for f in rows:
        # highway-env runs the same number of vehicles and 10 ms steps; large
        # fleets get fewer steps (it manages a few hundred updates per second
        # there), which leaves its updates-per-second figure unchanged
        n = int(f["vehicles"])
        hw_steps = int(min(f["plant_steps"], max(10, 20_000 // n)))
        hw = None if args.no_highway_env else highway_env(n, hw_steps)
        hw_cell, ratio = "-", "-"
        if hw is not None:
            hw_any = True
            hw_cell = f"{hw['updates_per_s']:,.0f}"
            ratio = f"{f['updates_per_s'] / hw['updates_per_s']:.1f}"
        print(f"{f['vehicles']:>9} {f['sim_s']:>6g} {f['wall_s']:>8.2f} {f['setup_s']:>8.2f} {f['rtf']:>8.1f} "
              f"{f['updates_per_s']:>14,.0f} {f['us_per_vehicle_period']:>14.1f} {f['joins']:>8} "
              f"{f['frames']:>7} {hw_cell:>18} {ratio:>6}")
    if args.no_highway_env:
        print("highway-env: skipped (--no-highway-env)")
    elif not hw_any:
        print("highway-env: not installed (python3 -m venv /tmp/hwenv && "
              "/tmp/hwenv/bin/pip install highway-env), no comparison")
    else:
        print("highway-env: highway-v0 with the same number of vehicles, 10 ms simulation "
              "steps (IDMVehicle traffic, no rendering); ratio = picc / highway-env "
              "vehicle-updates per second")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
