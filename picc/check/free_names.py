"""E0104: a free name that the interface in force does not declare.

Free names of a definition -- neither parameters, nor bound by ``new`` or an
input, nor ``b``/``r`` -- are the vehicle's interface; each must be a π name
(command, query, service or signal) of the interface in force.
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import analyse
from picc.diagnostics import Diagnostics, Note


def run(program: Program, diags: Diagnostics) -> None:
    iface = ("picc's built-in vehicle interface" if program.uses_prelude
             else "the interface in force")
    for info in analyse(program).defs:
        for free in info.unknown:
            text = free.ident.text
            notes = []
            if text in program.laws or text in program.observables:
                kind = "a law" if text in program.laws else "an observable"
                message = (f"`{text}` is {kind} of the interface, not a π name: laws and "
                           "observables are named by automata, never by processes")
            else:
                message = (f"`{text}` is not bound here and {iface} does not declare it")
                notes.append(Note("a free name must be a parameter, bound by `new` or an "
                                  "input, or a command, query, service or signal of the interface"))
            if free.suggestion is not None:
                message += f"; did you mean `{free.suggestion}`?"
            diags.error("E0104", message, free.ident.span, *notes)
