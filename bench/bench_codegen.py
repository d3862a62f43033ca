"""Microseconds per control period of GENERATED controllers (the example
compiled by ``picc compile``), and the compiler's own time.

    .venv/bin/python bench/bench_codegen.py [--quick]

Figures (medians of repeated runs, in CPU time so a loaded machine skews them
less; trace off unless said):
  * compile time of examples/platoon/platoon.pi (check + lower + generate);
  * Leader, Follower and Joiner idle loops (steady state, nothing to do but
    their recursion and waiting replications), trace off and on;
  * µs per vehicle-period during one join (Leader, Follower, Joiner, from the
    joiner's broadcast to the merge, ~32 periods);
  * a vehicle running N runnable replicated threads (N = 1, 10, 100), each
    `'keep_dist . Tick` once per period — the figure should grow linearly.
Issue 4's target: at most 20 µs per vehicle-period for the Leader and
Follower idle loops.
"""

from __future__ import annotations

import importlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.cli.compile import write_package
from picc.driver import compile_file
from picc.runtime import MemoryTransport, StaticObservations, Vid
from picc.runtime.transport import Broadcast

QUICK = "--quick" in sys.argv
REPEAT = 3 if QUICK else 7
PERIODS = 500 if QUICK else 3000

REPLICAS = """
behavior Spin {
    Spin = !r(x) . Tick
    Tick = 'keep_dist . Tick
}
"""


def build(spec: Path, out: Path, package: str):
    result = compile_file(str(spec), package=package)
    assert result.ok, [d.message for d in result.checked.diags]
    write_package(out, result.files)
    sys.path.insert(0, str(out))
    try:
        return importlib.import_module(package)
    finally:
        sys.path.remove(str(out))


def median_us(fn, repeat: int = REPEAT) -> float:
    return statistics.median(fn() for _ in range(repeat))


def idle(pkg, role: str, leader: int | None, trace: bool) -> float:
    def once() -> float:
        bus = MemoryTransport()
        bus.keep_log = False
        v = pkg.VehicleController(7, role, bus.endpoint(7),
                                  leader=Vid(leader) if leader else None, trace=trace)
        obs = StaticObservations({"dist_x": 30.0, "dist_y": 3.5, "speed": 20.0})
        for k in range(20):                   # reach steady state
            v.step(k * 0.1, obs)
        start = time.process_time()
        for k in range(20, 20 + PERIODS):
            v.step(k * 0.1, obs)
        return (time.process_time() - start) / PERIODS * 1e6
    return median_us(once)


def join(pkg) -> tuple[float, int]:
    """µs per vehicle-period over a whole join, and the periods it took."""
    periods_taken = [0]

    def once() -> float:
        bus = MemoryTransport()
        bus.keep_log = False
        cars = {1: pkg.VehicleController(1, "Leader", bus.endpoint(1), trace=False),
                2: pkg.VehicleController(2, "Follower", bus.endpoint(2), leader=Vid(1),
                                         trace=False),
                3: pkg.VehicleController(3, "Joiner", bus.endpoint(3), trace=False)}
        obs = {a: StaticObservations({"dist_x": 10.0, "dist_y": 0.0}) for a in cars}
        spent, steps, k = 0.0, 0, 0
        while cars[3].role != "Follower" or cars[2].mode != "Follow" or k < 5:
            now = k * 0.1
            for a, v in cars.items():
                start = time.process_time()
                out = v.step(now, obs[a])
                for req in out.requests:
                    v.answer(req.token, [req.args[0] == Vid(2)])
                spent += time.process_time() - start
                steps += 1
            k += 1
            assert k < 500, "the join did not complete"
        periods_taken[0] = k
        return spent / steps * 1e6
    return median_us(once), periods_taken[0]


def replicas(pkg, n: int) -> float:
    def once() -> float:
        bus = MemoryTransport()
        bus.keep_log = False
        v = pkg.VehicleController(7, "Spin", bus.endpoint(7), trace=False)
        src = bus.endpoint(99)
        obs = StaticObservations({"speed": 20.0})
        v.step(0.0, obs)
        for i in range(n):
            src.send(Broadcast(99, (Vid(i),)), 0.0)
        for k in range(1, 10):
            v.step(k * 0.1, obs)
        assert len(v.threads) == n + 1, len(v.threads)
        start = time.process_time()
        for k in range(10, 10 + PERIODS // 10):
            v.step(k * 0.1, obs)
        return (time.process_time() - start) / (PERIODS // 10) * 1e6
    return median_us(once)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        os.chdir(ROOT)
        start = time.process_time()
        n = 3 if QUICK else 10
        for _ in range(n):
            compile_file("examples/platoon/platoon.pi")
        compile_ms = (time.process_time() - start) / n * 1e3
        platoon = build(ROOT / "examples" / "platoon" / "platoon.pi", out, "platoon_bench")
        spec = out / "replicas.pi"
        spec.write_text(REPLICAS)
        spin = build(spec, out, "replicas_bench")

        print(f"compile examples/platoon/platoon.pi: {compile_ms:.1f} ms")
        print("generated controllers, µs per vehicle-period (median):")
        for role, leader in (("Leader", None), ("Follower", 1), ("Joiner", None)):
            off = idle(platoon, role, leader, trace=False)
            on = idle(platoon, role, leader, trace=True)
            print(f"  {role:8} idle      {off:7.2f}   (trace on {on:7.2f})")
        per, periods = join(platoon)
        print(f"  one join (L, F, J)  {per:7.2f}   over {periods} periods")
        base = None
        for n in (1, 10, 100):
            us = replicas(spin, n)
            base = base or us
            print(f"  {n:3} runnable replicated threads {us:8.2f}   "
                  f"({us / n:.2f} per thread, x{us / base:.1f} of 1 thread)")


if __name__ == "__main__":
    main()
