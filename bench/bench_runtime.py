"""Microseconds per vehicle-period of picc.runtime (issue 4's target: at most
20 µs for the Leader and Follower idle loops, growing linearly with the
number of runnable threads).

    .venv/bin/python bench/bench_runtime.py [--quick]

Prints medians over repeated runs, with trace on (the default a generated
controller runs with) and off, and ratios to the Follower idle loop.  Times
are the process's CPU time (``time.process_time``), so that other work on a
shared machine does not count (the join is timed step by step, the other
cases over runs of many periods).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from picc.runtime import MemoryTransport, StaticObservations, Vehicle, Vid
from picc.runtime.ir import BRecv, Call, Command, Fresh, Recv, Replicate
from picc.runtime.transport import Broadcast
from tests.runtime.asm import NEXT, Asm
from tests.runtime.join import Scenario
from tests.runtime.tables import platoon
from tests.runtime.util import program

QUICK = "--quick" in sys.argv
REPEAT = 3 if QUICK else 7
PERIODS = 500 if QUICK else 3000


def per_period(v: Vehicle, periods: int = PERIODS) -> float:
    """Median µs per period of ``v.step`` in steady state."""
    obs = StaticObservations({"dist_x": 30.0, "dist_y": 3.5})
    t = [0.0]

    def once() -> float:
        start = time.process_time()
        for _ in range(periods):
            t[0] += 0.1
            v.step(t[0], obs)
        return (time.process_time() - start) / periods * 1e6

    once()                     # warm up (and leave the start-up periods behind)
    return statistics.median(once() for _ in range(REPEAT))


def idle(role: str, trace: bool) -> float:
    net = MemoryTransport()
    v = Vehicle(platoon(), 1, role, net.endpoint(1), leader=Vid(9), trace=trace)
    return per_period(v)


def during_join(trace: bool) -> tuple[float, float, int]:
    """Median µs per step of the Follower and the Joiner over the periods of
    one join (first broadcast to the joiner's change of role)."""
    f_times: list[float] = []
    j_times: list[float] = []
    periods = 0
    for _ in range(REPEAT * 5):
        s = Scenario(platoon(), [(1, "Leader", None), (2, "Follower", 1), (3, "Joiner", None)],
                     {3: 2}, trace=trace)
        f, j = s.by_addr[2], s.by_addr[3]
        k = 0
        while j.role == "Joiner":
            k += 1
            s.cue()
            now = k * 0.1
            for v in s.vehicles:
                start = time.process_time()
                out = v.step(now, s.obs[v.address])
                dt = (time.process_time() - start) * 1e6
                for r in out.requests:
                    v.answer(r.token, (r.args[0] == Vid(2),))
                if v is f:
                    f_times.append(dt)
                elif v is j:
                    j_times.append(dt)
        periods = k
    return statistics.median(f_times), statistics.median(j_times), periods


def replicated(n: int, ticking: bool, trace: bool) -> float:
    """A vehicle whose ``!r(x) . P`` has spawned ``n`` copies: ticking
    (``P = 'tick . P``, all runnable every period) or blocked
    (``P = (new c) c(v)``, waiting for good)."""
    a = Asm("R")
    a.define("R", [], ["x"], 1)
    a.op(Replicate(NEXT), 1)
    a.op(BRecv((a.v("x"),), NEXT), 1)
    a.op(Call(("R", "T"), ()), 1)
    a.define("T", [], ["c", "v"], 2)
    if ticking:
        a.op(Command("tick", (), NEXT), 2)
        a.op(Call(("R", "T"), ()), 2)
    else:
        a.op(Fresh((a.v("c"),), NEXT), 2)
        a.op(Recv(a.v("c"), (a.v("v"),), NEXT), 2)
        a.op(Call(("R", "T"), ()), 2)
    net = MemoryTransport()
    v = Vehicle(program(a), 1, "R", net.endpoint(1), trace=trace)
    src = net.endpoint(2)
    obs = StaticObservations(default=0.0)
    v.step(0.05, obs)                            # the replicator reaches its guard
    for _ in range(n):
        src.send(Broadcast(2, (True,)), 0.06)
    v.step(0.1, obs)
    assert len(v.threads) == n + 1, len(v.threads)
    return per_period(v, max(100, PERIODS // 10))


def main() -> None:
    rows: list[tuple[str, float, float]] = []
    lead = (idle("Leader", True), idle("Leader", False))
    foll = (idle("Follower", True), idle("Follower", False))
    rows.append(("Leader idle", *lead))
    rows.append(("Follower idle", *foll))
    jt, jn = during_join(True), during_join(False)
    rows.append((f"Follower during a join ({jt[2]} periods)", jt[0], jn[0]))
    rows.append((f"Joiner during a join ({jt[2]} periods)", jt[1], jn[1]))
    for n in (10, 50, 100):
        rows.append((f"{n} replicated copies ticking", replicated(n, True, True),
                     replicated(n, True, False)))
    rows.append(("100 replicated copies blocked", replicated(100, False, True),
                 replicated(100, False, False)))
    base = foll[0]
    print(f"picc.runtime: µs per vehicle-period (median of {REPEAT} runs)")
    print(f"{'case':44s} {'trace on':>9s} {'trace off':>10s} {'ratio':>7s}")
    for name, on, off in rows:
        print(f"{name:44s} {on:9.2f} {off:10.2f} {on / base:7.2f}")
    print("ratio: trace-on time over the Follower idle loop's; target <= 20 µs for the idle loops")
    tick = {n: on for name, on, _ in rows for n in (10, 50, 100) if name.startswith(f"{n} ")
            and "ticking" in name}
    per_thread = (tick[100] - tick[10]) / 90
    print(f"marginal cost per runnable thread: {per_thread:.2f} µs "
          f"(10 -> 100 copies: x{tick[100] / tick[10]:.1f} for x10 threads)")


if __name__ == "__main__":
    main()
