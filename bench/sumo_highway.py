"""SUMO's side of bench/bench_sim.py: a straight two-lane highway, Krauss car
following, 10 ms steps, no protocol, no CAN, run through libsumo.

Runs inside the SUMO virtualenv (eclipse-sumo and libsumo from PyPI), not
picc's:

    SUMO_VENV/bin/python bench/sumo_highway.py VEHICLES STEPS

Prints one JSON line: vehicles on the road, steps, wall and CPU seconds of
the stepping (after the first step, which inserts them) and
vehicle-updates per second (one vehicle advanced by one step).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import libsumo
import sumo


def network(tmp: str, length_m: float) -> str:
    nodes = os.path.join(tmp, "hw.nod.xml")
    edges = os.path.join(tmp, "hw.edg.xml")
    net = os.path.join(tmp, "hw.net.xml")
    with open(nodes, "w") as f:
        f.write(f'<nodes><node id="a" x="0" y="0"/><node id="b" x="{length_m}" y="0"/></nodes>\n')
    with open(edges, "w") as f:
        f.write('<edges><edge id="hw" from="a" to="b" numLanes="2" speed="36.0"/></edges>\n')
    netconvert = os.path.join(sumo.SUMO_HOME, "bin", "netconvert")
    subprocess.run([netconvert, "-n", nodes, "-e", edges, "-o", net, "--no-warnings"],
                   check=True, capture_output=True)
    return net


def routes(tmp: str, n: int, length_m: float) -> str:
    """``n`` cars spread along the highway (both lanes), at 25 m/s."""
    path = os.path.join(tmp, "hw.rou.xml")
    gap = (length_m - 2000.0) / max(1, n // 2)
    with open(path, "w") as f:
        f.write('<routes>\n<vType id="car" carFollowModel="Krauss" length="4.5" '
                'maxSpeed="36" accel="2.6" decel="4.5" sigma="0.5"/>\n'
                '<route id="r" edges="hw"/>\n')
        for i in range(n):
            pos = 10.0 + gap * (i // 2)
            f.write(f'<vehicle id="v{i}" type="car" route="r" depart="0" departPos="{pos:.1f}" '
                    f'departLane="{i % 2}" departSpeed="25"/>\n')
        f.write("</routes>\n")
    return path


def main() -> None:
    n, steps = int(sys.argv[1]), int(sys.argv[2])
    # room for every car, and for the run: 25 m/s over the steps, 2 km spare
    length = max(20_000.0, 30.0 * n + 40.0 * steps * 0.01 + 2000.0)
    with tempfile.TemporaryDirectory() as tmp:
        net = network(tmp, length)
        rou = routes(tmp, n, length)
        libsumo.start(["sumo", "-n", net, "-r", rou, "--step-length", "0.01",
                       "--no-step-log", "--no-warnings", "--seed", "1"])
        libsumo.simulationStep()                  # inserts the cars
        on_road = libsumo.vehicle.getIDCount()
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            libsumo.simulationStep()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        still = libsumo.vehicle.getIDCount()
        libsumo.close()
    print(json.dumps({"vehicles": on_road, "vehicles_at_end": still, "steps": steps,
                      "wall_s": wall, "cpu_s": cpu, "updates_per_s": on_road * steps / cpu,
                      "updates_per_s_wall": on_road * steps / wall}))


if __name__ == "__main__":
    main()
