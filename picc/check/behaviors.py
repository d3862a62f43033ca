"""Behavior blocks and their definitions: each name once, and an entry point.

* E0114 a behavior block defined twice (the first one is checked);
* E0113 a behavior with no definition named after it (its entry point);
* E0101 a definition defined twice in one block.
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import incomplete
from picc.diagnostics import Diagnostics, Note


def run(program: Program, diags: Diagnostics) -> None:
    for b in program.spec.behaviors:
        first = program.behaviors.get(b.name.text)
        if first is not None and first is not b:
            diags.error("E0114", f"behavior `{b.name.text}` is defined twice",
                        b.name.span, Note("first defined here", first.name.span))
    quiet = incomplete(diags)
    for b in program.behaviors.values():
        names: dict[str, object] = {}
        for d in b.definitions:
            prev = names.get(d.name.text)
            if prev is not None:
                diags.error("E0101", f"`{d.name.text}` is defined twice in behavior "
                            f"`{b.name.text}`", d.name.span,
                            Note("first defined here", prev.name.span))  # type: ignore[attr-defined]
            else:
                names[d.name.text] = d
        if b.name.text not in names and not quiet:
            diags.error("E0113", f"behavior `{b.name.text}` has no entry point: it needs a "
                        f"definition named `{b.name.text}`", b.name.span)
