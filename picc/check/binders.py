"""Names bound by parameters, ``new`` and inputs.

* E0102 a name listed twice in one binding site (``A(y, y)``, ``(new x, x)``,
  ``c(u, u)``);
* E0103 binding ``b`` or ``r``, the broadcast channel.
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import BROADCAST, analyse
from picc.diagnostics import Diagnostics

_WHERE = {"parameter": "as a parameter", "new": "by `new`", "input": "by an input"}
_LISTED = {"parameter": "parameter", "new": "name in this `new`", "input": "name in this input"}


def run(program: Program, diags: Diagnostics) -> None:
    for info in analyse(program).defs:
        for b in info.binders:
            text = b.ident.text
            if b.duplicate:
                what = _LISTED[b.kind]
                diags.error("E0102", f"{what} `{text}` is listed twice", b.ident.span)
            if text in BROADCAST:
                diags.error("E0103", f"`{text}` cannot be bound {_WHERE[b.kind]}: `b` and `r` "
                            "are the broadcast channel (send with 'b<...>, receive with r(...)); "
                            "choose another name", b.ident.span)
