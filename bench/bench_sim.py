"""Simulator benchmark: start-up, the loop's real-time factor, fleets against SUMO.

    .venv/bin/python bench/bench_sim.py [--quick] [--repeat N] [--no-sumo] [--fresh-install]
                                        [--fleets-only]

1. ``picc simulate examples/platoon/homogeneous.toml``, the whole process
   (interpreter, imports, the spec's package from picc's cache, the 60 s
   run, the summary): median wall and CPU time of ``--repeat`` warm runs,
   and the summary's own ``startup_s`` and ``loop_s``; then one run with
   empty caches (the spec compiled, no numba cache) as the first run of a
   spec; with ``--fresh-install`` also the first run after installing picc
   from this checkout into a new virtualenv (pip builds the wheel, which
   compiles the kernels ahead of time: several minutes).
2. the loop's real-time factor (simulated time / the loop's time, setup
   excluded) for the homogeneous and heterogeneous experiments, everything in
   the loop (controllers, CAN buses, join rule, laws, sensors, metrics, RK4
   plant): medians of ``--repeat`` runs in one process.
3. fleets of 10, 100, 1,000 and 5,000 vehicles: platoons of six (leader +
   five followers) with four joiners alongside, one bus per platoon (a V2V
   cell; radio range 300 m, platoons 1 km apart), run 40 s so that the joins
   complete (the table says how many did; medians of ``min(--repeat, 3)``
   rounds, each round every size once, smallest first, so that a load that
   changes during the benchmark falls on every size), and the fixed and
   per-vehicle cost of a control period through the two smallest fleets,
   against which the larger ones' cost per vehicle-period is given.
   Against SUMO in the same run, each fleet run followed by a SUMO run of
   as many vehicles (medians likewise): libsumo, a straight two-lane highway, Krauss car following, 10 ms steps,
   no protocol, no CAN (``bench/sumo_highway.py``), in its own virtualenv,
   which this script creates on first use (``--sumo-venv``, default
   ``~/.cache/picc/bench-sumo``: ``pip install eclipse-sumo libsumo``).

A vehicle update is one vehicle advanced by one plant step (10 ms); a
vehicle-period one vehicle over one 100 ms control period (an idle vehicle,
one with nothing to do until a frame arrives for it, is not stepped and its
periods are counted as stepped: the table's ``idle`` column).  Rates and costs
are on CPU time (``time.process_time``, the child's rusage for whole
processes): the machine is shared, and wall time also counts the time other
work holds the CPU; wall figures are printed beside them.  Child processes
run without ``PYTHONDONTWRITEBYTECODE`` (a user's shell writes bytecode).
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
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics, SourceMap, render_all
from picc.sim import kernel
from picc.sim.loop import run
from picc.sim.prepare import prepare

HOMOGENEOUS = "examples/platoon/homogeneous.toml"
HETEROGENEOUS = "examples/platoon/heterogeneous.toml"
SUMO_VENV = Path.home() / ".cache" / "picc" / "bench-sumo"
FLEET_S = 40.0


def fleet_toml(n: int, spec: str) -> str:
    groups = max(1, n // 10)
    out = [f'[scenario]\nname = "fleet{n}"\nspec = "{spec}"\nduration_s = {FLEET_S}\nseed = 1\n',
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


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(extra)
    return env


def _child(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall and CPU seconds of a child process, and its stdout."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, out.stdout


def whole_process(picc: str, repeat: int) -> dict[str, float]:
    cmd = [picc, "simulate", HOMOGENEOUS, "--json", "--no-progress"]
    _child(cmd, _env())                                        # warm the caches
    rows = []
    for _ in range(repeat):
        wall, cpu, out = _child(cmd, _env())
        s = json.loads(out)
        rows.append((wall, cpu, s["startup_s"], s["loop_s"]))
    med = [statistics.median(c) for c in zip(*rows)]
    return {"wall_s": med[0], "cpu_s": med[1], "startup_s": med[2], "loop_s": med[3]}


def first_run(picc: str, env: dict[str, str]) -> tuple[float, float]:
    wall, cpu, _ = _child([picc, "simulate", HOMOGENEOUS, "--no-progress"], env)
    return wall, cpu


def fresh_install(tmp: str) -> tuple[float, float, float]:
    """Seconds to install picc from this checkout with its ``sim`` extra (what
    ``picc simulate`` needs) into a new virtualenv, and the
    wall and CPU time of its first ``picc simulate`` (every cache empty)."""
    venv = Path(tmp) / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    t0 = time.perf_counter()
    subprocess.run([str(venv / "bin" / "pip"), "install", "-q", f"{ROOT}[sim]"], check=True,
                   env=_env())
    install = time.perf_counter() - t0
    caches = Path(tmp) / "cache"
    wall, cpu = first_run(str(venv / "bin" / "picc"),
                          _env(XDG_CACHE_HOME=str(caches), PICC_CACHE_DIR=str(caches / "picc")))
    return install, wall, cpu


def in_loop(path: str, repeat: int) -> dict[str, float]:
    sc, ctl = _prepare(path)
    run(sc, ctl, duration_s=2.0)
    walls, cpus = [], []
    for _ in range(repeat):
        r = run(sc, ctl)
        walls.append(r.loop_s)
        cpus.append(r.loop_cpu_s)
    return {"sim_s": r.sim_time_s, "loop_s": statistics.median(walls),
            "loop_cpu_s": statistics.median(cpus), "mpc_solves": r.mpc_solves,
            "joins": sum(j.completed for j in r.joins), "of": len(r.joins)}


def _fleet_row(r: Any, nv: int) -> dict[str, Any]:
    """What the table needs of one fleet run (the run's trace is let go)."""
    return {"cpu_s": r.loop_cpu_s, "wall_s": r.loop_s, "sim_s": r.sim_time_s,
            "plant_steps": r.plant_steps, "periods": r.control_periods,
            "joins": sum(1 for j in r.joins if j.completed), "of": len(r.joins),
            "frames": sum(b.frames for b in r.bus_stats), "vehicles": nv,
            "idle": r.idle_periods / (nv * r.control_periods)}


def fleet_rounds(paths: dict[int, str], repeat: int, sumo_py: Path | None
                 ) -> list[tuple[dict[str, Any], dict[str, Any] | None]]:
    """Each fleet ``repeat`` times in rounds (every size once a round, smallest
    first), each run followed by a SUMO run of as many vehicles: a load that
    changes during the benchmark falls on every size alike, and each pair of
    runs sees the same load.  Medians per size."""
    prepared = {}
    for n, path in paths.items():
        sc, ctl = _prepare(path)
        run(sc, ctl, duration_s=1.0)                       # warm: kernels, caches
        prepared[n] = (sc, ctl)
    rows: dict[int, list[dict[str, Any]]] = {n: [] for n in paths}
    sumos: dict[int, list[dict[str, Any]]] = {n: [] for n in paths}
    for _ in range(repeat):
        for n, (sc, ctl) in prepared.items():
            rows[n].append(_fleet_row(run(sc, ctl), len(sc.vehicles)))
            if sumo_py is not None:
                got = sumo(sumo_py, n, int(min(4000, max(300, 1_000_000 // n))))
                if got is not None:
                    sumos[n].append(got)
    out = []
    for n in paths:
        rs = sorted(rows[n], key=lambda r: r["cpu_s"])
        mid = rs[len(rs) // 2]               # the median run (odd repeat), its joins
        cpu = statistics.median(r["cpu_s"] for r in rs)
        nv = mid["vehicles"]
        f = {"vehicles": nv, "sim_s": mid["sim_s"], "cpu_s": cpu,
             "wall_s": statistics.median(r["wall_s"] for r in rs),
             "updates_per_s": nv * mid["plant_steps"] / cpu,
             "us_per_vp": 1e6 * cpu / (nv * mid["periods"]),
             "us_per_period": 1e6 * cpu / mid["periods"],
             "joins": min(r["joins"] for r in rs), "of": mid["of"], "frames": mid["frames"],
             "idle": mid["idle"],
             "spread": rs[-1]["cpu_s"] / rs[0]["cpu_s"]}
        s = None
        if sumos[n]:
            s = {"updates_per_s": statistics.median(x["updates_per_s"] for x in sumos[n]),
                 "vehicles": sumos[n][0]["vehicles"], "runs": len(sumos[n])}
        out.append((f, s))
    return out


def fixed_and_per_vehicle(small: dict[str, Any], large: dict[str, Any]) -> tuple[float, float]:
    """(fixed, per vehicle): the CPU time of a control period [µs] as
    ``fixed + per_vehicle * n`` through two fleets' figures: what the loop
    costs a period whatever the fleet's size, and what each vehicle adds."""
    b = (large["us_per_period"] - small["us_per_period"]) / (large["vehicles"] - small["vehicles"])
    return small["us_per_period"] - b * small["vehicles"], b


def sumo_python(venv: Path, install: bool) -> Path | None:
    py = venv / "bin" / "python"
    ok = py.exists() and subprocess.run([str(py), "-c", "import libsumo, sumo"],
                                        check=False, capture_output=True).returncode == 0
    if ok or not install:
        return py if ok else None
    print(f"  installing eclipse-sumo and libsumo into {venv} (once) ...", flush=True)
    try:
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "eclipse-sumo", "libsumo"],
                       check=True, timeout=1800)
    except (subprocess.SubprocessError, OSError) as e:
        print(f"  SUMO could not be installed: {e}", file=sys.stderr)
        return None
    return py


def sumo(py: Path, n: int, steps: int) -> dict[str, float] | None:
    try:
        out = subprocess.run([str(py), str(ROOT / "bench" / "sumo_highway.py"), str(n),
                              str(steps)], capture_output=True, text=True, timeout=1800,
                             check=True)
    except (subprocess.SubprocessError, OSError) as e:
        print(f"  SUMO failed for {n} vehicles: {e}", file=sys.stderr)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fleets of 10 and 100 only")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-sumo", action="store_true", help="skip the SUMO comparison")
    ap.add_argument("--sumo-venv", type=Path, default=SUMO_VENV)
    ap.add_argument("--fleets-only", action="store_true",
                    help="section 3 alone (the fleets and SUMO)")
    ap.add_argument("--fresh-install", action="store_true",
                    help="also time the first run after installing into a new virtualenv")
    args = ap.parse_args()
    os.chdir(ROOT)
    picc = str(Path(sys.executable).with_name("picc"))
    print(f"picc simulator benchmark (medians of {args.repeat}; kernels: {kernel.BACKEND}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    targets: list[str] = []

    if not args.fleets_only:
        print("\n1. picc simulate homogeneous (60 s simulated), whole process")
        w = whole_process(picc, args.repeat)
        print(f"   warm: {w['wall_s']:.2f} s wall, {w['cpu_s']:.2f} s CPU; the summary's "
              f"startup_s {w['startup_s']:.2f} s, loop_s {w['loop_s']:.3f} s")
        targets.append(f"whole process warm <= 1.0 s: {w['cpu_s']:.2f} s CPU, {w['wall_s']:.2f} s "
                       f"wall: {verdict(w['cpu_s'] <= 1.0)} (CPU)")
        with tempfile.TemporaryDirectory() as tmp:
            wall, cpu = first_run(picc, _env(PICC_CACHE_DIR=str(Path(tmp) / "picc"),
                                             NUMBA_CACHE_DIR=str(Path(tmp) / "numba")))
            print(f"   first run of the spec (empty picc and numba caches): {wall:.2f} s wall, "
                  f"{cpu:.2f} s CPU")
        if args.fresh_install:
            with tempfile.TemporaryDirectory() as tmp:
                install, wall, cpu = fresh_install(tmp)
            print(f"   fresh install (pip install of this checkout into a new virtualenv: "
                  f"{install:.0f} s), then its first run: {wall:.2f} s wall, {cpu:.2f} s CPU")
            targets.append(f"first run after a fresh install <= 5 s: {wall:.2f} s wall: "
                           f"{verdict(wall <= 5.0)}")

        print("\n2. the loop's real-time factor (setup excluded), everything in the loop")
        for name, path, target in (("homogeneous", HOMOGENEOUS, 1000.0),
                                   ("heterogeneous", HETEROGENEOUS, 500.0)):
            h = in_loop(path, args.repeat)
            rtf_cpu, rtf_wall = h["sim_s"] / h["loop_cpu_s"], h["sim_s"] / h["loop_s"]
            print(f"   {name}: {h['sim_s']:g} s simulated in {h['loop_cpu_s']:.3f} s CPU "
                  f"({h['loop_s']:.3f} s wall): {rtf_cpu:,.0f}x real time on CPU, {rtf_wall:,.0f}x "
                  f"on wall; {h['mpc_solves']} MPC solves; joins {h['joins']}/{h['of']}")
            targets.append(f"in-loop real-time factor {name} >= {target:,.0f}x: {rtf_cpu:,.0f}x "
                           f"(CPU): {verdict(rtf_cpu >= target)}")

    sizes = (10, 100) if args.quick else (10, 100, 1000, 5000)
    print(f"\n3. fleets, {FLEET_S:g} s simulated, everything in the loop; SUMO (libsumo, "
          "Krauss, 10 ms steps, no protocol) in the same run")
    py = None if args.no_sumo else sumo_python(args.sumo_venv, install=True)
    rounds = max(1, min(args.repeat, 3))
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for n in sizes:
            paths[n] = os.path.join(tmp, f"fleet{n}.toml")
            Path(paths[n]).write_text(fleet_toml(n, str(ROOT / "examples/platoon/platoon.pi")),
                                      encoding="utf-8")
        rows = fleet_rounds(paths, rounds, py)
    print(f"   {'vehicles':>8} {'CPU s':>7} {'wall s':>7} {'µs/veh-period':>14} "
          f"{'veh-updates/s':>14} {'joins':>9} {'frames':>8} {'idle':>5} {'SUMO upd/s':>12} "
          f"{'ratio':>6}")
    for f, s in rows:
        ratio = f"{f['updates_per_s'] / s['updates_per_s']:.2f}" if s else "-"
        sumo_cell = f"{s['updates_per_s']:,.0f}" if s else "-"
        joins = f"{f['joins']}/{f['of']}"
        print(f"   {f['vehicles']:>8} {f['cpu_s']:>7.2f} {f['wall_s']:>7.2f} "
              f"{f['us_per_vp']:>14.1f} {f['updates_per_s']:>14,.0f} "
              f"{joins:>9} {f['frames']:>8} {f['idle']:>5.0%} {sumo_cell:>12} {ratio:>6}")
    print(f"   (medians of {rounds} rounds, every size once a round, each run followed by a SUMO "
          "run; slowest / fastest run: " + ", ".join(f"{f['spread']:.2f}" for f, _ in rows) + "; "
          "idle: the vehicle-periods in which a vehicle with nothing to do was not stepped, "
          "counted as stepped)")
    if len(rows) > 1:
        a, b = fixed_and_per_vehicle(rows[0][0], rows[1][0])
        print(f"   through the {rows[0][0]['vehicles']} and {rows[1][0]['vehicles']} vehicle "
              f"fleets a control period costs {a:,.0f} µs whatever the size and {b:.1f} µs per "
              "vehicle" + ("; the larger fleets' cost per vehicle-period over that line: " +
                           ", ".join(f"{f['vehicles']:,}: "
                                     f"{f['us_per_vp'] / (b + a / f['vehicles']):.2f}x"
                                     for f, _ in rows[2:]) if len(rows) > 2 else ""))
    costs = [f["us_per_vp"] for f, _ in rows]
    spread = max(costs) / min(costs)
    targets.append(f"cost per vehicle-period flat within 1.5x over {sizes[0]}..{sizes[-1]}: "
                   f"{spread:.2f}x: {verdict(spread <= 1.5)}")
    targets.append("every fleet's joins complete: " + ", ".join(
        f"{f['joins']}/{f['of']}" for f, _ in rows))
    for f, s in rows:
        if f["vehicles"] == 1000 and s:
            r = f["updates_per_s"] / s["updates_per_s"]
            targets.append(f">= 1.0x SUMO's vehicle-updates/s at 1,000 vehicles: {r:.2f}x: "
                           f"{verdict(r >= 1.0)}")
    if py is None:
        print("   SUMO: skipped" + (" (--no-sumo)" if args.no_sumo else " (not installed)"))

    print("\ntargets (issue 15):")
    for t in targets:
        print(f"   {t}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
