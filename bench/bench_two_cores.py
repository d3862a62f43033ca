"""What two cores of this machine give two independent processes: the
ceiling of any campaign engine's speedup here.

    .venv/bin/python bench/bench_two_cores.py [--runs 40] [--rounds 3]

Each round runs the homogeneous experiment ``--runs`` times in one process
alone, then in two processes at once (no Dask, nothing shared but the
machine), and prints the CPU per run of each and the throughput of the pair
against the one: 2.0x on two cores that each deliver what one delivers
alone.  bench/bench_sweep.py's cluster speedup is to be read against it.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def child(runs: int) -> None:
    from picc.diagnostics import Diagnostics, SourceMap
    from picc.sim import report
    from picc.sim.loop import run
    from picc.sim.prepare import prepare
    prepared = prepare(str(ROOT / "examples/platoon/homogeneous.toml"), Diagnostics(), SourceMap())
    assert prepared is not None
    sc, ctl = prepared
    report.summary(run(sc, ctl, seed=0))            # warm: caches, kernels
    c0 = time.process_time()
    for i in range(runs):
        report.summary(run(sc, ctl, seed=i))
    print((time.process_time() - c0) / runs)


def _start(runs: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, __file__, "--child", str(runs)],
                            stdout=subprocess.PIPE, text=True)


def _ms(p: subprocess.Popen[str]) -> float:
    out, _ = p.communicate()
    return 1000 * float(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child)
        return
    ratios = []
    for k in range(args.rounds):
        alone = _ms(_start(args.runs))
        a, b = _start(args.runs), _start(args.runs)
        pa, pb = _ms(a), _ms(b)
        ratio = (1 / pa + 1 / pb) / (1 / alone)
        ratios.append(ratio)
        print(f"round {k + 1}: alone {alone:.1f} ms CPU a run | two at once {pa:.1f} and "
              f"{pb:.1f} ms | the pair's throughput {ratio:.2f}x the one's", flush=True)
    print(f"median of {len(ratios)}: {statistics.median(ratios):.2f}x "
          "(2.00x: two full cores)")


if __name__ == "__main__":
    main()
