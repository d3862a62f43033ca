"""How long ``picc conform`` takes on the logs of the two shipped experiments
(nine vehicles, one bus) and on a fleet of 100 vehicles (ten platoons of six
with four joiners each, one CAN group per platoon; the fleet of
``bench/bench_sim.py``).  Each log is made first with ``picc simulate --out``
(not timed); then ``picc conform`` runs ``--repeat`` times in a process of
its own: wall and CPU time, medians.  Targets: the nine-vehicle log in at most
5 s, the 100-vehicle log in at most 60 s, judged on the process's CPU time
(the machine is shared: wall time is mostly other work's) and, printed
beside it, on wall time.

Usage: ``python bench/bench_conform.py [--repeat N] [--fleet N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from bench_sim import fleet_toml


def _picc(*args: str) -> tuple[float, float, str, int]:
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "picc", *args], capture_output=True, text=True,
                       cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p.stdout, p.returncode


def bench(name: str, scenario: str, tmp: str, repeat: int, target: float) -> None:
    out = os.path.join(tmp, name)
    wall, _, _, code = _picc("simulate", scenario, "--out", out, "--no-progress", "--json")
    if code != 0:
        print(f"{name:<14} picc simulate failed (exit {code})")
        return
    log = os.path.join(out, "can.log")
    rows = []
    doc: dict[str, object] = {}
    for _ in range(repeat):
        w, c, stdout, code = _picc("conform", log, "--scenario", scenario, "--json")
        doc = json.loads(stdout)
        rows.append((w, c, float(doc["seconds"])))  # type: ignore[arg-type]
    w, c, check = (statistics.median(x) for x in zip(*rows))
    verdict = {True: "conforms", False: "DIVERGES", None: "unknown"}[doc["conforms"]]  # type: ignore[index]
    print(f"{name:<14} {doc['vehicles']:>4} {doc['buses']:>5} {doc['messages']:>8} "
          f"{w:>8.2f} {c:>8.2f} {check:>8.2f} {doc['peak_states_per_vehicle']:>6}  {verdict} "
          f"(exit {code}); target <= {target:g} s: {'met' if c <= target else 'NOT met'} in CPU, "
          f"{'met' if w <= target else 'not met'} in wall time "
          f"(log made in {wall:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fleet", type=int, default=100, help="vehicles in the fleet (default 100)")
    args = ap.parse_args()
    print(f"load average at the start: {os.getloadavg()[0]:.1f} (2 cores); medians of "
          f"{args.repeat}")
    print(f"{'log':<14} {'veh.':>4} {'buses':>5} {'messages':>8} {'wall s':>8} {'CPU s':>8} "
          f"{'check s':>8} {'peak':>6}  verdict")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("homogeneous", "heterogeneous"):
            bench(name, str(ROOT / "examples" / "platoon" / f"{name}.toml"), tmp, args.repeat,
                  5.0)
        fleet = Path(tmp) / f"fleet{args.fleet}.toml"
        fleet.write_text(fleet_toml(args.fleet, str(ROOT / "examples" / "platoon" / "platoon.pi")))
        bench(f"fleet{args.fleet}", str(fleet), tmp, args.repeat, 60.0)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print("wall and CPU: the whole picc conform process (start-up, reading the log and the "
          "spec included); check: the check alone (wall)")


if __name__ == "__main__":
    main()
