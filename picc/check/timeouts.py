"""E0115: ``after(t)`` whose argument is not a positive, finite number of seconds.

``after(t)`` counts control time (``docs/semantics.md``, "Timeouts"), so ``t``
must be a number of seconds greater than zero and finite: ``after(x)`` (a
name), ``after(-1)``, ``after(0)`` and ``after(1e999)`` (which overflows to
infinity) are all reported here, each with what was written.
"""

from __future__ import annotations

import math

from picc.check.model import Program
from picc.check.walk import analyse
from picc.diagnostics import Diagnostics

# the largest timeout picc accepts: about 31.7 years of control time; a larger
# one is almost certainly a typo, and beyond 2**53 periods time stops advancing
MAX_SECONDS = 1e9


def run(program: Program, diags: Diagnostics) -> None:
    for info in analyse(program).defs:
        for after in info.timeouts:
            t, text = after.seconds, after.text
            if t is None:
                why = f"`{text}` is a name; write the number of seconds, as in `after(2.0)`"
            elif math.isinf(t) or math.isnan(t) or t > MAX_SECONDS:
                why = f"`{text}` is too large (at most {MAX_SECONDS:g} s)"
            elif t <= 0:
                why = f"`{text}` is not greater than zero"
            else:
                continue
            diags.error("E0115", f"`after` takes a positive, finite number of seconds: {why}",
                        after.span)
