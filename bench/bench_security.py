"""What authenticated frames and a broadcast flood cost on the homogeneous
experiment (examples/platoon/homogeneous.toml).

Configurations, run ``--runs`` times each, interleaved (run 1 of every
configuration, then run 2 ...: the shared machine's load falls on all alike);
the compiled controllers come from the cache, so set-up is not in the figures:

1. plain: security off, no attack (the reference), 60 s simulated;
2. secured: ``[can] security = "hmac-sha256"``, 60 s;
3. plain + flood: security off and a 500 frames/s broadcast flood from
   made-up addresses (``[[can.attacks]] kind = "flood"``), over the first
   ``--off-s`` seconds only: the flood reaches the controllers (every fake
   broadcast starts a thread in every follower), the slowdown grows with time;
4. secured + flood, 60 s: the flood is refused (one check per frame on the
   simulated bus, shared by all receivers) and the joins complete.  Against
   a secured bus the attacker repeats 1,024 frames made when it starts (each
   is refused whatever its content: ``picc.sim.attacks.FLOOD_POOL``), the
   bus times a repeated frame once, and each period's frames are queued at
   once (``SimNode.send_set``: a run of them that go on the bus alone is
   timed, counted, delivered and checked in one step, with the result of
   queuing each alone; docs/security.md, "Frames queued in bulk").

Printed per configuration: joins completed, collisions, the busiest 100 ms
window's bus load, median frame latency, frames refused (summed over the
receivers), the medians of the loop's wall time (``Result.loop_s``) and CPU
time (``loop_cpu_s``), the simulated attacker's own CPU time (making its
frames), CPU time per simulated second and its ratio to the same
configuration without the flood (secured: to plain); the load average before
and after.  Read the CPU ratios: wall time on a shared machine is mostly
other work's.

    .venv/bin/python bench/bench_security.py
    .venv/bin/python bench/bench_security.py --runs 5 --rate 500
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import attacks, report
from picc.sim.loop import run
from picc.sim.prepare import prepare

HOMOGENEOUS = ROOT / "examples/platoon/homogeneous.toml"


def scenario(folder: Path, name: str, can: str, duration: float | None = None) -> Path:
    text = HOMOGENEOUS.read_text(encoding="utf-8").replace(
        'spec = "platoon.pi"', f'spec = "{ROOT / "examples/platoon/platoon.pi"}"')
    if duration is not None:
        text = text.replace("duration_s = 60.0", f"duration_s = {duration}")
    path = folder / f"{name}.toml"
    path.write_text(text + "\n[can]\n" + can, encoding="utf-8")
    return path


def prepared(path: Path) -> tuple:
    diags = Diagnostics()
    sources = SourceMap()
    got = prepare(str(path), diags, sources)
    if got is None:
        sys.exit(render_all(diags.items, sources))
    return got


def making_frames(sc, ctl, seconds: float) -> float:
    """CPU time the flood attacker of ``sc`` spends making its frames over
    ``seconds`` simulated, alone: its frames go nowhere (no bus, no receiver),
    so this is what the attacker's own work adds to a flooded run."""
    from picc.can.simbus import SimBus

    class Nowhere:                  # a simulated node's sending methods, doing nothing
        def send_frame(self, *args: object) -> None:
            pass

        def frame(self, *args: object) -> object:
            return args

        def send_record(self, *args: object) -> None:
            pass

        def frame_set(self, *args: object) -> object:
            return args

        def send_set(self, *args: object) -> None:
            pass

    sec = sc.security.for_group(0) if sc.security is not None else None
    att = attacks.Attacker(SimBus(), ctl.codec, [a for a in sc.attacks if a.group == 0], sec,
                           {v.address for v in sc.vehicles}, 0)
    att.node = Nowhere()
    period = sc.control_period_s
    c = time.process_time()
    for k in range(round(seconds / period) + 1):
        att.step(k * period, (k + 1) * period)
    return time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rate", type=float, default=500.0, help="flood frames per second")
    ap.add_argument("--off-s", type=float, default=4.0,
                    help="simulated seconds of the unauthenticated flood run")
    args = ap.parse_args()
    flood = f'[[can.attacks]]\nkind = "flood"\nrate_hz = {args.rate}\n'
    secured = 'security = "hmac-sha256"\n'
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        os.environ.setdefault("PICC_CACHE_DIR", str(folder / "cache"))
        configs = [
            ("plain", scenario(folder, "plain", ""), 60.0),
            ("secured", scenario(folder, "secured", secured), 60.0),
            ("plain + flood", scenario(folder, "pflood", flood, args.off_s), args.off_s),
            ("secured + flood", scenario(folder, "sflood", secured + flood), 60.0),
        ]
        ready = [prepared(path) for _, path, _ in configs]
        run(*ready[0])                      # warm: caches, JIT
        load0 = os.getloadavg()
        wall: list[list[float]] = [[] for _ in configs]
        cpu: list[list[float]] = [[] for _ in configs]
        own: list[list[float]] = [[] for _ in configs]
        summaries: list[dict] = [{} for _ in configs]
        for _ in range(args.runs):          # interleaved: the machine's load hits all alike
            for i, (sc, ctl) in enumerate(ready):
                r = run(sc, ctl)
                wall[i].append(r.loop_s)
                cpu[i].append(r.loop_cpu_s)
                own[i].append(making_frames(sc, ctl, configs[i][2]) if sc.attacks else 0.0)
                summaries[i] = report.summary(r)
        load1 = os.getloadavg()
    med = statistics.median
    # each configuration against the same without the flood; secured against plain
    ref_of = {"plain": 0, "secured": 0, "plain + flood": 0, "secured + flood": 1}
    print(f"homogeneous experiment, flood {args.rate:g} frames/s, median of {args.runs} "
          f"interleaved runs; load average {load0[0]:.2f} before, {load1[0]:.2f} after "
          f"({os.cpu_count()} cores)")
    print(f"{'configuration':<22}{'sim s':>6}{'joins':>6}{'coll':>5}{'max load':>9}"
          f"{'latency':>9}{'refused':>8}{'loop s':>8}{'cpu s':>7}{'attacker':>9}"
          f"{'cpu/sim s':>10}{'ratio':>7}")
    for i, (name, _, sim_s) in enumerate(configs):
        s = summaries[i]
        c, sec = s["can"], s["security"]
        ref = med(cpu[ref_of[name]]) / configs[ref_of[name]][2]
        print(f"{name:<22}{sim_s:>6g}{s['joins']['completed']:>4}/4{s['collisions']:>5}"
              f"{100 * c['max_bus_load']:>8.2f}%{1000 * c['latency_median_s']:>7.2f}ms"
              f"{sum(sec['rejected'].values()):>8}{med(wall[i]):>8.3f}{med(cpu[i]):>7.3f}"
              f"{med(own[i]):>9.3f}{med(cpu[i]) / sim_s:>10.4f}"
              f"{med(cpu[i]) / sim_s / ref:>7.2f}")
    print("ratio: CPU time per simulated second against the same configuration without "
          "the flood (secured against plain: the cost of authentication); attacker: the "
          "CPU time of the simulated attacker making its frames, part of cpu s")
    sflood, sec_ = med(cpu[3]), med(cpu[1])
    n_flood = summaries[3]["security"]["attack_frames"]["flood"]
    verdict = "met" if sflood / sec_ <= 2.0 and summaries[3]["joins"]["completed"] == 4 \
        else "NOT met"
    print(f"target: the flood slows the secured run by <= 2x and all joins complete: "
          f"{sflood / sec_:.2f}x, {summaries[3]['joins']['completed']}/4 joins: {verdict}")
    print(f"secured + flood: {sflood / sec_:.2f}x the secured run's CPU time, "
          f"{med(wall[3]) / med(wall[1]):.2f}x its wall time; without the attacker's own "
          f"work {(sflood - med(own[3])) / sec_:.2f}x; "
          f"{1e6 * (sflood - sec_) / max(1, n_flood):.1f} us of CPU per flood frame")


if __name__ == "__main__":
    main()
