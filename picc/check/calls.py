"""Calls: every process used is defined, with the right number of arguments.

* E0105 a process used but never defined (a call resolves to a definition of
  its own behavior first, then to another behavior's entry point);
* E0106 a call with the wrong number of arguments.  ``A`` and ``A()`` are the
  same call of a definition with no parameters.
"""

from __future__ import annotations

import difflib

from picc.check.model import Program
from picc.check.walk import analyse, incomplete
from picc.diagnostics import Diagnostics, Note


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def run(program: Program, diags: Diagnostics) -> None:
    quiet = incomplete(diags)
    for info in analyse(program).defs:
        for call, target in info.calls:
            name = call.name.text
            if target is None:
                if quiet:
                    continue
                local = list(program.definitions.get(info.behavior, {}))
                close = difflib.get_close_matches(name, local + list(program.behaviors), n=1)
                hint = f"; did you mean `{close[0]}`?" if close else ""
                diags.error("E0105", f"process `{name}` is not defined in behavior "
                            f"`{info.behavior}` and is no behavior's name{hint}", call.name.span)
                continue
            where, definition = target
            want = len(definition.params)
            got = len(call.args)
            if want == got:
                continue
            params = ", ".join(p.text for p in definition.params)
            takes = (f"takes {_plural(want, 'argument')} ({params})" if want
                     else "takes no arguments")
            owner = "" if where == info.behavior else f" (the entry point of behavior `{where}`)"
            diags.error("E0106", f"`{name}`{owner} {takes}, but this call gives {got}",
                        call.name.span,
                        Note(f"`{name}` is defined here", definition.name.span))
