"""View models: every name, order and piece of source text the templates
print, decided here.  Templates only place these strings.

Order: behaviors, automata, definitions, states, modes, transitions and
parameters in source order (it matters: state numbers, firing order, the
reading order of the spec); interface names, imports and module lists sorted.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

from picc import __version__
from picc.codegen import pterms, pysource
from picc.codegen.names import Namer, comment, literal
from picc.lower.guards import CompiledGuard
from picc.runtime.ir import AutomatonTable, BehaviorTable, ProgramTable, TransitionTable


@dataclass(frozen=True)
class Header:
    """The first lines of every generated file."""

    version: str
    spec_hash: str
    spec_name: str          # comment-safe


@dataclass(frozen=True)
class StateView:
    source: str             # State(...)
    comment: str            # [index] line N: π term


@dataclass(frozen=True)
class DefView:
    key: str                # literal
    source: str             # DefInfo(...)
    comment: str            # the definition's spec line
    states: tuple[StateView, ...]


@dataclass(frozen=True)
class BehaviorView:
    header: Header
    module: str
    imports: tuple[str, ...]
    comment: str
    name: str               # literal
    definitions: tuple[DefView, ...]
    signals_out: str
    signals_in: str
    path: str


@dataclass(frozen=True)
class GuardView:
    function: str           # guard_make_space_0
    comment: str            # the transition's spec line
    expr: str               # Python source
    obs: str                # parameter names, "_obs" when unused
    p: str
    v: str


@dataclass(frozen=True)
class TransitionView:
    comment: str
    fields: tuple[tuple[str, str], ...]     # (keyword, source)


@dataclass(frozen=True)
class ModeView:
    key: str
    comment: str
    fields: tuple[tuple[str, str], ...]
    transitions: tuple[TransitionView, ...]


@dataclass(frozen=True)
class AutomatonView:
    header: Header
    module: str
    imports: tuple[str, ...]
    typing_imports: tuple[str, ...]
    comment: str
    guards: tuple[GuardView, ...]
    params: tuple[tuple[str, str], ...]     # (key, ParamInfo(...))
    fields: tuple[tuple[str, str], ...]     # name, variables, initial, ...
    modes: tuple[ModeView, ...]
    tail: tuple[tuple[str, str], ...]       # inputs, outputs, line


@dataclass(frozen=True)
class ControllerView:
    header: Header
    modules: tuple[str, ...]                # sorted, for the import line
    behaviors: tuple[tuple[str, str], ...]  # (literal name, module)
    automata: tuple[tuple[str, str], ...]
    roles: tuple[tuple[str, str], ...]
    interface: tuple[tuple[str, str], ...]
    types: tuple[tuple[str, str], ...]      # (literal name, source of its object types)
    spec_path: str
    spec_hash: str
    role_names: str                         # behaviors a vehicle can start in (no params)


@dataclass(frozen=True)
class InitView:
    header: Header
    exports: tuple[str, ...]
    export_literals: tuple[str, ...]


class SpecLines:
    """The lines of the spec and of the files it imports, for comments pointing
    back at them: ``line 20: Ident(y) = ...`` (the main spec) or
    ``other.pi line 3: ...`` (an imported file)."""

    def __init__(self, text: str, path: str = "",
                 sources: Callable[[str, int], str | None] | None = None) -> None:
        # numbered as the parser numbers them: by "\n" only
        self.lines = [line.removesuffix("\r") for line in text.split("\n")]
        self.path = path
        self.sources = sources

    def at(self, line: int, path: str = "") -> str:
        if not path or path == self.path:
            where = f"line {line}"
            text = self.lines[line - 1] if 1 <= line <= len(self.lines) else None
        else:
            where = f"{os.path.basename(path)} line {line}"
            text = self.sources(path, line) if self.sources else None
        return comment(f"{where}: {text.strip()}" if text is not None else where)


def header(table: ProgramTable, spec_path: str) -> Header:
    return Header(__version__, comment(table.spec_hash), comment(os.path.basename(spec_path)))


def behavior_view(b: BehaviorTable, module: str, hdr: Header, lines: SpecLines) -> BehaviorView:
    by_entry = sorted(b.definitions.values(), key=lambda d: d.entry)
    bounds = [d.entry for d in by_entry] + [len(b.states)]
    ranges = {d.name: (start, stop) for d, start, stop in zip(by_entry, bounds, bounds[1:])}
    defs = []
    imports = {"BehaviorTable", "DefInfo", "State"}
    for d in b.definitions.values():            # source order
        start, stop = ranges[d.name]
        states = []
        for i in range(start, stop):
            st = b.states[i]
            imports |= pysource.classes(st.op)
            term = pterms.show(st.op, d.slots, b.states)
            states.append(StateView(
                f"State({literal(st.name)}, {st.line}, {pysource.value(st.op)})",
                comment(f"[{i}] line {st.line}: {term}")))
        defs.append(DefView(literal(d.name), pysource.value(d), lines.at(d.line, b.path),
                            tuple(states)))
    return BehaviorView(hdr, module, tuple(sorted(imports, key=str.lower)), comment(f"behavior {b.name}"),
                        literal(b.name), tuple(defs), pysource.value(b.signals_out),
                        pysource.value(b.signals_in), literal(os.path.basename(b.path)))


def _transition_fields(t: TransitionTable, guard_fn: str | None) -> tuple[tuple[str, str], ...]:
    return (
        ("line", literal(t.line)),
        ("signal", literal(t.signal)),
        ("guard", guard_fn or "None"),
        ("guard_text", literal(t.guard_text)),
        ("resets", pysource.value(t.resets)),
        ("emits", pysource.value(t.emits)),
        ("target", literal(t.target)),
        ("become", literal(t.become)),
        ("priority", literal(t.priority)),
    )


def automaton_view(a: AutomatonTable, module: str, hdr: Header, lines: SpecLines) -> AutomatonView:
    namer = Namer()
    guards: list[GuardView] = []
    modes: list[ModeView] = []
    for m in a.modes.values():
        tviews = []
        for i, t in enumerate(m.transitions):
            fn: str | None = None
            if t.guard is not None:
                if not isinstance(t.guard, CompiledGuard):
                    raise TypeError(f"transition at line {t.line}: only guards lowered by "
                                    "picc.lower can be printed")
                fn = namer.name("guard_", f"{m.name}_{i}")
                o, p, v = pysource.guard_uses(t.guard.tree)
                guards.append(GuardView(fn, lines.at(t.line, a.path), pysource.guard(t.guard.tree),
                                        "obs" if o else "_obs", "p" if p else "_p",
                                        "v" if v else "_v"))
            tviews.append(TransitionView(lines.at(t.line, a.path), _transition_fields(t, fn)))
        modes.append(ModeView(literal(m.name), lines.at(m.line, a.path), (
            ("name", literal(m.name)),
            ("line", literal(m.line)),
            ("longitudinal", pysource.value(m.longitudinal)),
            ("lateral", pysource.value(m.lateral)),
        ), tuple(tviews)))
    imports = {"AutomatonTable", "ModeTable", "ParamInfo" if a.params else "", "LawRef"}
    if any(m.transitions for m in a.modes.values()):
        imports.add("TransitionTable")
    if guards:
        imports.add("Observations")
    params = tuple((literal(k), pysource.value(p)) for k, p in a.params.items())
    return AutomatonView(
        hdr, module, tuple(sorted((i for i in imports if i), key=str.lower)),
        ("Mapping",) if guards else (),
        lines.at(a.line, a.path), tuple(guards), params,
        (("name", literal(a.name)),
         ("variables", pysource.value(a.variables)),
         ("initial", literal(a.initial)),
         ("initial_resets", pysource.value(a.initial_resets))),
        tuple(modes),
        (("inputs", pysource.value(a.inputs)),
         ("outputs", pysource.value(a.outputs)),
         ("line", literal(a.line)),
         ("path", literal(os.path.basename(a.path)))),
    )


def module_names(table: ProgramTable) -> tuple[dict[str, str], dict[str, str]]:
    """Module of each behavior and automaton: ``behavior_<snake>``, ``automaton_<snake>``,
    numbered when two spec names give the same module name."""
    namer = Namer({"controller"})
    behaviors = {name: namer.name("behavior_", name) for name in table.behaviors}
    automata = {name: namer.name("automaton_", name) for name in table.automata}
    return behaviors, automata


def controller_view(table: ProgramTable, hdr: Header, bmods: dict[str, str],
                    amods: dict[str, str], spec_path: str) -> ControllerView:
    return ControllerView(
        hdr,
        tuple(sorted([*bmods.values(), *amods.values()])),
        tuple((literal(n), bmods[n]) for n in table.behaviors),
        tuple((literal(n), amods[n]) for n in table.automata),
        tuple((literal(b), literal(a)) for b, a in table.roles.items()),
        tuple((literal(n), literal(table.interface[n])) for n in sorted(table.interface)),
        tuple((literal(n), pysource.value(table.types[n])) for n in sorted(table.types)),
        literal(os.path.basename(spec_path)),
        literal(table.spec_hash),
        pysource.value(tuple(n for n, b in table.behaviors.items() if not b.entry.params)),
    )


def init_view(hdr: Header) -> InitView:
    exports = ("PROGRAM", "ROLES", "VehicleController")
    return InitView(hdr, exports, tuple(literal(e) for e in exports))
