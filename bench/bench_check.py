"""How fast is ``picc check``?  Definitions per second, and the ratio to lark's bare parse.

Generates specs of 1,000, 10,000 and 100,000 definitions -- behaviors of ten
definitions each, shaped like the paper's Follower -- and times, for each,

* the full pipeline ``picc.driver.check_file`` (read, parse to the AST, every
  check of ``picc.check.PASSES``), and
* ``picc.syntax.parser.bare_lark().parse(text)``: lark's LALR parse of the same
  text into its own tree, with no positions and no transformer -- once as lark
  runs by default and once with the cyclic garbage collector paused, as picc
  runs its own parse (``picc.syntax.parser.no_gc``), so that the ratio does
  not flatter picc.

Each figure is the median of a few runs, in CPU seconds of this process (the
machine may be shared), the three measurements interleaved.  Target: ratio <= 2 and time growing
linearly with size (constant definitions per second).

Then, for the largest size, the **whole process**: ``picc check SPEC`` against
a process that imports lark and parses the same text with ``bare_lark()``
(lark's defaults, the garbage collector on), each the median of ``--runs``
runs in CPU seconds of the child (its rusage), interpreter start-up and exit
included.  Target (issue 15): picc at most 1.3x the bare parse.

    .venv/bin/python bench/bench_check.py            # 1k, 10k, 100k
    .venv/bin/python bench/bench_check.py --sizes 1000 10000 --runs 5
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lark import Lark

from picc.driver import check_file
from picc.syntax.parser import bare_lark, no_gc

BEHAVIOR = """\
behavior F{i} {{
    Wait(y)          = y . 'merge_done
    Align(y)         = 'align_start . align_done . 'y . Wait(y)
    Rcv_Ldr(y)       = y(nldr) . 'set_ldr<nldr> . Align(y)
    Send_Ldr(y)      = get_ldr(ldr) . 'y<ldr> . Rcv_Ldr(y)
    Respond(y, flag) = flag:[True => Send_Ldr(y), False => Follow]
    Ident(y)         = get_id(id) . 'y<id> . y(flag) . Respond(y, flag)
    Cooperate        = !r(x) . (new y)('x<y> . Ident(y))
    Follow           = 'keep_dist . Follow
    Choose(y)        = y(v) . 'set_ldr<v> . Follow + tau . Wait(y)
    F{i}             = Follow || Cooperate || (new y) Choose(y) || tau . F{j}
}}
"""
DEFS_PER_BEHAVIOR = 10


def generate(n_definitions: int) -> str:
    """A spec of ``n_definitions`` definitions that checks without errors."""
    n = max(1, n_definitions // DEFS_PER_BEHAVIOR)
    # each entry point also calls the next behavior's (a change of role), so the
    # reachability and call checks see cross-behavior calls too
    return "".join(BEHAVIOR.format(i=i, j=(i + 1) % n) for i in range(n))


def _cpu(fn: Callable[[], object]) -> float:
    """CPU seconds of this process spent in fn() (other processes on a shared
    machine do not count, as they would in wall-clock time)."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def _bare_no_gc(lark: Lark, text: str) -> None:
    with no_gc():
        lark.parse(text)


BARE_PROCESS = """
import gc, sys
sys.setrecursionlimit(100_000)
sys.path.insert(0, sys.argv[2])
from picc.syntax.parser import bare_lark
if sys.argv[3] == "no-gc":
    gc.disable()
bare_lark().parse(open(sys.argv[1], encoding="utf-8").read())
"""


def _child_cpu(cmd: list[str]) -> float:
    """CPU seconds (user + system) of a child process run to its end."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def whole_process(path: Path, runs: int) -> tuple[float, float, float, float, float]:
    """Median CPU seconds of ``picc check path``, of a bare lark parse process
    (lark's defaults) and of one with the garbage collector off, and the
    medians of the per-run ratios to each."""
    root = str(Path(__file__).resolve().parent.parent)
    picc = [str(Path(sys.executable).with_name("picc")), "check", str(path)]
    bare = [sys.executable, "-c", BARE_PROCESS, str(path), root]
    checks, bares, nogcs = [], [], []
    for _ in range(runs):
        checks.append(_child_cpu(picc))
        bares.append(_child_cpu([*bare, "gc"]))
        nogcs.append(_child_cpu([*bare, "no-gc"]))
    med = statistics.median
    return (med(checks), med(bares), med(nogcs), med(c / b for c, b in zip(checks, bares)),
            med(c / b for c, b in zip(checks, nogcs)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000])
    ap.add_argument("--runs", type=int, default=3, help="runs per figure (median)")
    ap.add_argument("--profile", action="store_true", help="cProfile the largest check_file run")
    ap.add_argument("--no-process", action="store_true",
                    help="skip the whole-process comparison at the largest size")
    args = ap.parse_args(argv)
    sys.setrecursionlimit(100_000)
    lark = bare_lark()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            text = generate(size)
            path = Path(tmp) / f"bench_{size}.pi"
            path.write_text(text, encoding="utf-8")
            result = check_file(str(path))           # warm-up, and a sanity check
            errors = result.diags.errors()
            if errors:
                print(f"generated spec has errors: {errors[:3]}", file=sys.stderr)
                return 1
            # the three measurements interleaved, run after run, so that a slow
            # spell of the machine hits all of them alike
            checks, bares, bares_nogc = [], [], []
            for _ in range(args.runs):
                checks.append(_cpu(partial(check_file, str(path))))
                bares.append(_cpu(partial(lark.parse, text)))
                bares_nogc.append(_cpu(partial(_bare_no_gc, lark, text)))
            med = statistics.median
            rows.append((size, len(text), med(checks), med(bares), med(bares_nogc),
                         med(c / b for c, b in zip(checks, bares)),
                         med(c / b for c, b in zip(checks, bares_nogc)), len(result.diags)))
        process = None if args.no_process else \
            whole_process(Path(tmp) / f"bench_{args.sizes[-1]}.pi", args.runs)
        if args.profile:
            import cProfile
            import pstats
            path = Path(tmp) / f"bench_{args.sizes[-1]}.pi"
            prof = cProfile.Profile()
            prof.runcall(check_file, str(path))
            pstats.Stats(prof).sort_stats("cumulative").print_stats(30)
    print(f"{'definitions':>12} {'bytes':>11} {'check [s]':>10} {'bare [s]':>9} "
          f"{'bare no-gc [s]':>15} {'defs/s (check)':>15} {'ratio':>6} {'ratio no-gc':>12} {'diags':>6}")
    for size, nbytes, t_check, t_bare, t_bare_nogc, ratio, ratio_nogc, ndiags in rows:
        print(f"{size:>12,} {nbytes:>11,} {t_check:>10.3f} {t_bare:>9.3f} {t_bare_nogc:>15.3f} "
              f"{size / t_check:>15,.0f} {ratio:>6.2f} {ratio_nogc:>12.2f} {ndiags:>6}")
    if process is not None:
        pc, bc, nc, ratio, ratio_nogc = process
        print(f"whole process at {args.sizes[-1]:,} definitions: picc check {pc:.2f} s CPU, "
              f"bare lark parse {bc:.2f} s CPU (with the collector off {nc:.2f} s): ratio "
              f"{ratio:.2f} (target <= 1.3: {'met' if ratio <= 1.3 else 'NOT met'}), "
              f"{ratio_nogc:.2f} to the collector-off parse")
    print(f"(CPU seconds, medians of {args.runs} interleaved runs; ratio = check_file time / "
          "lark's bare parse of the same text, median of the per-run ratios;\n picc pauses the "
          "cyclic garbage collector while it parses and walks the AST, 'no-gc' times lark's "
          "parse under the same condition)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
