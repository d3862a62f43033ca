"""The checked view of a spec that every later stage reads.

:func:`build_program` gathers the declarations of the main file, its imports
and (when the spec declares no interface) the prelude into one
:class:`Program` with lookup tables.  Duplicate declarations are reported by
the checks, not here: the tables keep the first of each name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from picc.syntax import ast

PI_KINDS = ("command", "query", "service", "signal")


@dataclass
class Program:
    """All declarations in force for one spec, by name, in source order."""

    path: str
    spec: ast.Spec
    behaviors: dict[str, ast.Behavior] = field(default_factory=dict)
    interfaces: dict[str, ast.Interface] = field(default_factory=dict)
    members: dict[str, ast.Member] = field(default_factory=dict)       # π names in force
    laws: dict[str, ast.Member] = field(default_factory=dict)
    observables: dict[str, ast.Member] = field(default_factory=dict)
    automata: dict[str, ast.Automaton] = field(default_factory=dict)
    roles: dict[str, ast.Role] = field(default_factory=dict)            # by behavior name
    uses_prelude: bool = False
    # definitions per behavior, by name (first of each name)
    definitions: dict[str, dict[str, ast.Definition]] = field(default_factory=dict)

    def resolve(self, behavior: str, name: str) -> tuple[str, ast.Definition] | None:
        """Where a call ``name`` inside ``behavior`` goes: a local definition first,
        then another behavior's entry point (a change of role)."""
        local = self.definitions.get(behavior, {}).get(name)
        if local is not None:
            return behavior, local
        if name in self.behaviors:
            entry = self.definitions.get(name, {}).get(name)
            if entry is not None:
                return name, entry
        return None

    def entry(self, behavior: str) -> ast.Definition | None:
        return self.definitions.get(behavior, {}).get(behavior)

    def automaton_of(self, behavior: str) -> ast.Automaton | None:
        role = self.roles.get(behavior)
        return self.automata.get(role.automaton.text) if role else None


def _interface_members(iface: ast.Interface, by_name: dict[str, ast.Interface],
                       seen: set[str]) -> list[ast.Member]:
    if iface.name.text in seen:
        return []
    seen.add(iface.name.text)
    out: list[ast.Member] = []
    for parent in iface.extends:
        p = by_name.get(parent.text)
        if p is not None:
            out.extend(_interface_members(p, by_name, seen))
    out.extend(iface.members)
    return out


def build_program(spec: ast.Spec, imported: tuple[ast.Spec, ...] = (),
                  prelude: ast.Spec | None = None) -> Program:
    """Merge the main spec with its imports and the prelude into lookup tables.

    The prelude's interfaces are always available to ``extends``; they are in
    force only when no loaded file declares an interface of its own.
    """
    prog = Program(path=spec.path, spec=spec)
    files = (spec, *imported)
    declared = [i for f in files for i in f.interfaces]
    prelude_ifaces = list(prelude.interfaces) if prelude else []
    by_name: dict[str, ast.Interface] = {}
    for iface in prelude_ifaces + declared:
        by_name.setdefault(iface.name.text, iface)
    in_force = declared if declared else prelude_ifaces
    prog.uses_prelude = not declared
    for iface in declared:
        prog.interfaces.setdefault(iface.name.text, iface)
    for iface in in_force:
        for m in _interface_members(iface, by_name, set()):
            table = (prog.laws if m.kind == "law" else
                     prog.observables if m.kind == "observable" else prog.members)
            table.setdefault(m.name.text, m)
    for f in files:
        for b in f.behaviors:
            prog.behaviors.setdefault(b.name.text, b)
            defs = prog.definitions.setdefault(b.name.text, {})
            for d in b.definitions:
                defs.setdefault(d.name.text, d)
        for a in f.automata:
            prog.automata.setdefault(a.name.text, a)
        for r in f.roles:
            prog.roles.setdefault(r.behavior.text, r)
    return prog
