"""E0110: replication that is not input-guarded once calls are unfolded.

``!P`` makes a copy of P each time P's first input receives, so P must start
with an input in every way it can start (``!r(x) . P``, ``!Listen(x)`` where
``Listen`` starts with an input, ``!(a(x) . P + c(y) . Q)``).  A timeout is a
guard too: ``!after(1.0) . P`` starts a copy of P each second of control time.
"""

from __future__ import annotations

from picc.check.heads import DESCRIBE, heads
from picc.check.model import Program
from picc.check.walk import analyse
from picc.diagnostics import Diagnostics
from picc.syntax import ast


def _start(p: ast.Process) -> ast.Process:
    while isinstance(p, ast.Restrict):
        p = p.body
    return p


def run(program: Program, diags: Diagnostics) -> None:
    h = heads(program)
    for info in analyse(program).defs:
        for repl in info.repls:
            kinds = h.kinds_of(info.behavior, repl.body)
            bad = sorted(k for k in kinds if k not in ("input", "after"))
            if not kinds or not bad:
                continue
            what = " or ".join(DESCRIBE[k] for k in bad)
            body = _start(repl.body)
            if isinstance(body, ast.Call):
                how = f"`{body.name.text}` starts with {what}"
                span = body.name.span
            else:
                how = f"the replicated process starts with {what}"
                span = body.prefix.span if isinstance(body, ast.Seq) else body.span
            diags.error("E0110", f"replication must be input-guarded: {how}; write it "
                        "as !c(x) . P so that a copy is made each time c receives", span)
