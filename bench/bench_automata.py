"""Time the automaton, interface, unit and role checks.

    .venv/bin/python bench/bench_automata.py

Prints milliseconds per run for the example and for synthetic automata with
many modes (a chain of modes, each with several guarded transitions), so that
the pairwise competition check (E0221) can be watched as sizes grow.
"""

from __future__ import annotations

import time
from pathlib import Path

from picc.check import automata, interfaces, roles, units
from picc.check.model import build_program
from picc.diagnostics import Diagnostics, SourceMap
from picc.driver import check_file, prelude_spec
from picc.syntax.parser import parse

PASSES = (interfaces, automata, units, roles)


def synthetic(n_modes: int, per_mode: int) -> str:
    lines = ["behavior Car {", "    Car = 'align_start . align_done . Car", "}",
             "automaton CarHA {", "    param d_x: m = 10.0", "    param eps_x: m = 0.5",
             "    var L", "    initial M0 / L := ldr"]
    for i in range(n_modes):
        lines += [f"    mode M{i} {{", "        x' = f_x(L)", "        y' = g_y"]
        for j in range(per_mode):
            nxt = (i + 1 + j) % n_modes
            lines.append(f"        when |dist_x(L) - {j * 2}.0 * d_x| < eps_x / align_done -> M{nxt}")
        lines.append("        on align_start -> M0")
        lines.append("    }")
    lines += ["}", "role Car : CarHA"]
    return "\n".join(lines) + "\n"


def time_passes(text: str, repeat: int) -> tuple[float, int]:
    d = Diagnostics()
    spec = parse(text, "s.pi", d)
    prog = build_program(spec, (), prelude_spec(Diagnostics(), SourceMap()))
    t0 = time.perf_counter()
    for _ in range(repeat):
        diags = Diagnostics()
        for p in PASSES:
            p.run(prog, diags)
    return (time.perf_counter() - t0) / repeat * 1000, len(diags)


def main() -> None:
    t0 = time.perf_counter()
    for _ in range(10):
        check_file("examples/platoon/platoon.pi")
    print(f"check_file(examples/platoon/platoon.pi), all passes: "
          f"{(time.perf_counter() - t0) / 10 * 1000:.1f} ms")
    ms, n = time_passes(Path("examples/platoon/platoon.pi").read_text(encoding="utf-8"), 50)
    print(f"automata/interface/unit/role passes on the example: {ms:.2f} ms ({n} diagnostics)")
    for n_modes, per_mode in ((10, 3), (100, 3), (100, 10), (20, 40)):
        ms, n = time_passes(synthetic(n_modes, per_mode), 3)
        print(f"{n_modes} modes x {per_mode} guarded transitions: {ms:.1f} ms ({n} diagnostics)")


if __name__ == "__main__":
    main()
