"""W0102: a definition that no behavior's entry point can reach.

Every behavior's entry point is a root; a call reaches the definition it
resolves to (its own behavior's first, then another behavior's entry point).
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import analyse, incomplete
from picc.diagnostics import Diagnostics


def run(program: Program, diags: Diagnostics) -> None:
    if incomplete(diags):
        return
    defs = analyse(program).defs
    by_def = {id(info.definition): info for info in defs}
    reached: set[int] = set()
    work = []
    for name in program.behaviors:
        entry = program.entry(name)
        if entry is not None and id(entry) in by_def:
            reached.add(id(entry))
            work.append(by_def[id(entry)])
    while work:
        info = work.pop()
        for _, target in info.calls:
            if target is not None and id(target[1]) not in reached and id(target[1]) in by_def:
                reached.add(id(target[1]))
                work.append(by_def[id(target[1])])
    for info in defs:
        d = info.definition
        if id(d) in reached:
            continue
        if program.entry(info.behavior) is None:
            continue    # E0113 already says the behavior has no entry point
        if program.definitions[info.behavior].get(d.name.text) is not d:
            continue    # a duplicate (E0101)
        diags.warning("W0102", f"`{d.name.text}` is never reached from any behavior's entry "
                      "point", d.name.span)
