"""W0101: a parameter or a bound name that is never used.

Names starting with ``_`` are exempt (write ``c(_ignored)`` to receive and drop).
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import BROADCAST, analyse
from picc.diagnostics import Diagnostics

_WHAT = {"parameter": "parameter", "new": "name made by `new`", "input": "name received by this input"}


def run(program: Program, diags: Diagnostics) -> None:
    for info in analyse(program).defs:
        for b in info.binders:
            text = b.ident.text
            if b.used or b.duplicate or text.startswith("_") or text in BROADCAST:
                continue
            owner = f" of `{info.definition.name.text}`" if b.kind == "parameter" else ""
            diags.warning("W0101", f"{_WHAT[b.kind]} `{text}`{owner} is never used",
                          b.ident.span)
