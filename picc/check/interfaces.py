"""Checks of interface declarations (E0301-E0305).

An interface lists the π names of the vehicle (commands, queries, services,
signals) and what automata may name (laws, observables).  ``extends`` takes
in the members of other interfaces, the prelude's ``vehicle`` included; a
member may not be declared again, in the interface or over an inherited one.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

from picc.check.model import Program
from picc.diagnostics import Diagnostics, Note
from picc.syntax import ast

BROADCAST = ("b", "r")


@lru_cache(maxsize=1)
def prelude_interfaces() -> tuple[ast.Interface, ...]:
    """The interfaces of the packaged prelude (``picc/prelude/vehicle.pi``)."""
    from picc.diagnostics import Diagnostics as _D
    from picc.syntax.parser import parse

    text = resources.files("picc.prelude").joinpath("vehicle.pi").read_text(encoding="utf-8")
    return parse(text, "<prelude>/vehicle.pi", _D()).interfaces


def _ancestors(iface: ast.Interface, by_name: dict[str, ast.Interface]) -> list[ast.Interface]:
    out: list[ast.Interface] = []
    stack = [p.text for p in reversed(iface.extends)]
    seen: set[str] = {iface.name.text}
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        parent = by_name.get(name)
        if parent is not None:
            out.append(parent)
            stack += [p.text for p in reversed(parent.extends)]
    return out


def _cyclic(iface: ast.Interface, by_name: dict[str, ast.Interface]) -> bool:
    stack = [p.text for p in iface.extends]
    seen: set[str] = set()
    while stack:
        name = stack.pop()
        if name == iface.name.text:
            return True
        if name in seen:
            continue
        seen.add(name)
        parent = by_name.get(name)
        if parent is not None:
            stack += [p.text for p in parent.extends]
    return False


def run(prog: Program, diags: Diagnostics) -> None:
    """Duplicate interfaces and members, unknown or cyclic `extends`, b/r as members."""
    by_name: dict[str, ast.Interface] = {}
    for iface in prelude_interfaces():
        by_name.setdefault(iface.name.text, iface)
    declared: dict[str, ast.Interface] = {}
    for iface in prog.spec.interfaces:
        first = declared.setdefault(iface.name.text, iface)
        if first is not iface:
            diags.error("E0301", f"interface `{iface.name.text}` is declared twice",
                        iface.name.span, Note("first declared here", first.name.span))
    for name, iface in prog.interfaces.items():
        by_name[name] = iface
    for iface in declared.values():
        for parent in iface.extends:
            if parent.text not in by_name:
                diags.error("E0303", f"`{iface.name.text}` extends `{parent.text}`, which is not "
                            f"an interface (known: {', '.join(sorted(by_name))})", parent.span)
        if _cyclic(iface, by_name):
            diags.error("E0305", f"interface `{iface.name.text}` extends itself (through "
                        f"`extends`)", iface.name.span)
        inherited: dict[str, tuple[ast.Member, ast.Interface]] = {}
        for ancestor in _ancestors(iface, by_name):
            for m in ancestor.members:
                inherited.setdefault(m.name.text, (m, ancestor))
        seen: dict[str, ast.Member] = {}
        for m in iface.members:
            if m.name.text in BROADCAST:
                diags.error("E0304", f"`{m.name.text}` is the broadcast channel (`'b<x>`, "
                            f"`r(x)`) and cannot be an interface member", m.name.span)
                continue
            first_m = seen.setdefault(m.name.text, m)
            if first_m is not m:
                diags.error("E0302", f"`{m.name.text}` is declared twice in interface "
                            f"`{iface.name.text}`", m.name.span,
                            Note(f"first declared here, as a {first_m.kind}", first_m.name.span))
            elif m.name.text in inherited:
                other, source = inherited[m.name.text]
                diags.error("E0302", f"`{m.name.text}` is already a {other.kind} of interface "
                            f"`{source.name.text}`, which `{iface.name.text}` extends",
                            m.name.span, Note("declared here", other.name.span))
