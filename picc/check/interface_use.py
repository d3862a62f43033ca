"""Interface names used in their kind's direction, with the declared arity.

``docs/semantics.md``: a command is an output, a query an input, a
service an output whose first object is the reply channel (the answer comes
back on it), a signal either (automata are checked against signals by the
automaton checks).  ``b`` only sends, ``r`` only receives.

* E0107 an interface name used against its kind's direction;
* E0108 an interface name used with the wrong number of values;
* E0109 ``b`` used as an input or ``r`` as an output.
"""

from __future__ import annotations

from picc.check.model import Program
from picc.check.walk import ChannelUse, analyse
from picc.diagnostics import Diagnostics, Note
from picc.syntax import ast


def _values(n: int) -> str:
    return f"{n} value{'' if n == 1 else 's'}"


def _shown(vals: tuple[ast.Value, ...] | tuple[ast.Ident, ...]) -> str:
    return ", ".join(v.text if isinstance(v, ast.Ident) else str(v.value) for v in vals)


def _as_output(name: str, vals: tuple[ast.Value, ...] | tuple[ast.Ident, ...]) -> str:
    return f"'{name}<{_shown(vals)}>" if vals else f"'{name}"


def _as_input(name: str, vals: tuple[ast.Value, ...] | tuple[ast.Ident, ...]) -> str:
    return f"{name}({_shown(vals)})" if vals else name


def _broadcast(use: ChannelUse, diags: Diagnostics) -> None:
    text = use.channel.text
    if text == "b" and use.direction == "in":
        diags.error("E0109", "`b` only sends broadcasts ('b<x>); receive them with r(...)",
                    use.channel.span)
    elif text == "r" and use.direction == "out":
        diags.error("E0109", "`r` only receives broadcasts (r(x)); send them with 'b<...>",
                    use.channel.span)


def run(program: Program, diags: Diagnostics) -> None:
    for info in analyse(program).defs:
        for use in info.channels:
            text = use.channel.text
            member = program.members.get(text)
            if member is None:
                _broadcast(use, diags)
                continue
            _check(use, member, diags)


def _check(use: ChannelUse, member: ast.Member, diags: Diagnostics) -> None:
    name = use.channel.text
    span = use.channel.span
    declared = Note(f"`{name}` is declared here as a {member.kind}", member.span)
    want = len(member.params)
    p = use.prefix
    if member.kind == "command":
        if isinstance(p, ast.Input):
            diags.error("E0107", f"`{name}` is a command, used as an output "
                        f"(`{_as_output(name, p.binders)}`), not as an input", span, declared)
        elif len(p.objects) != want:
            diags.error("E0108", f"command `{name}` sends {_values(want)}, "
                        f"but this output gives {len(p.objects)}", span, declared)
    elif member.kind == "query":
        if isinstance(p, ast.Output):
            diags.error("E0107", f"`{name}` is a query, used as an input "
                        f"(`{_as_input(name, p.objects)}`), not as an output", span, declared)
        elif len(p.binders) != want:
            diags.error("E0108", f"query `{name}` answers {_values(want)}, "
                        f"but this input receives {len(p.binders)}", span, declared)
    elif member.kind == "service":
        if isinstance(p, ast.Input):
            diags.error("E0107", f"`{name}` is a service, used as an output whose first "
                        f"object is the reply channel (`'{name}<z, ...> . z(...)`), "
                        "not as an input", span, declared)
        elif len(p.objects) != want + 1:
            diags.error("E0108", f"service `{name}` takes a reply channel and "
                        f"{_values(want)}, so {want + 1} objects, but this output gives "
                        f"{len(p.objects)}", span, declared)
        elif not isinstance(p.objects[0], ast.Ident):
            diags.error("E0108", f"the first object of service `{name}` is the reply "
                        "channel, a name, not a constant", p.objects[0].span, declared)
    elif member.kind == "signal":
        n = len(p.objects) if isinstance(p, ast.Output) else len(p.binders)
        if n:
            diags.error("E0108", f"signal `{name}` carries no values, but this "
                        f"{'output gives' if isinstance(p, ast.Output) else 'input receives'} {n}",
                        span, declared)
