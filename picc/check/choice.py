"""E0112: a choice branch that does not start with an input, ``tau``, a match
or ``after(t)`` -- or an output branch where a sender could not give up.

Checked after unfolding calls (``Go + c(x) . P`` where ``Go = 'drive . Go``
starts with an output).  A branch that is itself a choice is checked as one.

One output may be a branch when the choice also has an ``after(t)`` branch
(``'x<v> . P + after(2.0) . Q``): the sender offers ``v`` and gives up when
the timeout fires first (``docs/semantics.md``, "Giving up a send").  The
output must be written as the branch's first prefix, on a bound name: a
command, a signal, a service or a broadcast never waits, so it cannot be
what a choice waits for.
"""

from __future__ import annotations

from picc.check.heads import DESCRIBE, heads
from picc.check.model import Program
from picc.check.walk import BROADCAST, analyse
from picc.diagnostics import Diagnostics
from picc.syntax import ast

_OK = frozenset({"input", "tau", "match", "after"})
_GUARDS = "an input, `tau`, a match or `after(t)`"


def _start(p: ast.Process) -> ast.Process:
    while isinstance(p, ast.Restrict):
        p = p.body
    return p


def run(program: Program, diags: Diagnostics) -> None:
    h = heads(program)
    for info in analyse(program).defs:
        for choice in info.choices:
            starts = [_start(b) for b in choice.branches]
            kinds = [frozenset() if isinstance(s, ast.Choice) else h.kinds_of(info.behavior, s)
                     for s in starts]
            has_timeout = any("after" in k for k in kinds)
            outputs = 0
            for start, ks in zip(starts, kinds):
                if isinstance(start, ast.Choice):
                    continue
                bad = sorted(ks - _OK)
                if not bad:
                    continue
                out = start.prefix if isinstance(start, ast.Seq) else None
                if bad == ["output"] and isinstance(out, ast.Output):
                    name = out.channel.text
                    if name in BROADCAST or name in program.members:
                        what = ("a broadcast" if name in BROADCAST
                                else f"{program.members[name].kind} `{name}`")
                        diags.error("E0112", f"this branch starts with an output on {what}, "
                                    "which never waits, so a choice cannot wait for it; each "
                                    f"branch of a choice must start with {_GUARDS}",
                                    out.span)
                        continue
                    outputs += 1
                    if not has_timeout:
                        diags.error("E0112", "an output can be a branch of a choice only "
                                    "beside an `after(t)` branch, so that the sender can give "
                                    f"up; add one, or start this branch with {_GUARDS}",
                                    out.span)
                    elif outputs > 1:
                        diags.error("E0112", "a choice may have one output branch; a second "
                                    "offer could be taken together with the first", out.span)
                    continue
                what = " or ".join(DESCRIBE[k] for k in bad)
                if isinstance(start, ast.Call):
                    how, span = f"`{start.name.text}` starts with {what}", start.name.span
                elif isinstance(start, ast.Seq):
                    how, span = f"this branch starts with {what}", start.prefix.span
                else:
                    how, span = f"this branch is {what}", start.span
                diags.error("E0112", f"{how}; each branch of a choice must start with "
                            f"{_GUARDS} (an output only as the first prefix of a branch, "
                            "beside an `after(t)` branch)", span)
