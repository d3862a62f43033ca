"""One scope-resolving walk over every definition, shared by the process checks.

Not a check itself: :func:`analyse` visits each definition of each behavior
once (iteratively, so deep processes cannot exhaust the stack) and records what
the checks of this package read -- every binder and whether it is used, every
free name, every use of a free channel (an interface name or the broadcast
channel ``b``/``r``), every call with where it resolves, and every replication
and choice.  The result is cached for the last program analysed, so the
passes listed in ``PASSES`` share one walk.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

from picc.check.model import Program
from picc.diagnostics import Diagnostics
from picc.syntax import ast
from picc.syntax.parser import MAX_IDENT, RESERVED, no_gc

BROADCAST = ("b", "r")
OUTPUT_ONLY = ("command", "service")   # kinds a π input may not use


@dataclass(slots=True)
class Binder:
    """A name bound by a parameter, a ``new`` or an input, and whether it is used."""

    ident: ast.Ident
    kind: str            # "parameter", "new" or "input"
    used: bool = False
    duplicate: bool = False   # listed twice in the same binding site


@dataclass(frozen=True, slots=True)
class ChannelUse:
    """A prefix on a free channel: an interface name or ``b``/``r``."""

    channel: ast.Ident
    direction: str           # "out" or "in"
    prefix: ast.Output | ast.Input


@dataclass(frozen=True, slots=True)
class FreeName:
    """A free name that is neither ``b``/``r`` nor a π name of the interface."""

    ident: ast.Ident
    suggestion: str | None


@dataclass(slots=True)
class DefInfo:
    """What the walk found in one definition."""

    behavior: str
    definition: ast.Definition
    binders: list[Binder] = field(default_factory=list)
    unknown: list[FreeName] = field(default_factory=list)
    channels: list[ChannelUse] = field(default_factory=list)
    calls: list[tuple[ast.Call, tuple[str, ast.Definition] | None]] = field(default_factory=list)
    repls: list[ast.Repl] = field(default_factory=list)
    choices: list[ast.Choice] = field(default_factory=list)
    timeouts: list[ast.After] = field(default_factory=list)


@dataclass(slots=True)
class Analysis:
    """Every definition's :class:`DefInfo`, in source order."""

    defs: list[DefInfo]


_cache: list[tuple[Program, Analysis]] = []


def analyse(program: Program) -> Analysis:
    """The walk's result for ``program`` (computed once, then cached)."""
    if _cache and _cache[0][0] is program:
        return _cache[0][1]
    defs = []
    with no_gc():
        for b in checked_behaviors(program):
            first = program.definitions.get(b.name.text, {})
            for d in b.definitions:
                if first.get(d.name.text) is d:     # a duplicate (E0101) is not checked
                    defs.append(_walk(program, b.name.text, d))
    result = Analysis(defs)
    _cache[:] = [(program, result)]
    return result


def incomplete(diags: Diagnostics) -> bool:
    """Whether parsing skipped part of the input (a syntax error): then a missing
    definition may just be one that could not be read, and the checks that
    depend on every definition being there (undefined process, no entry point,
    unreachable definition) stay silent rather than cascade."""
    return any(d.code.startswith("E00") for d in diags)


def checked_behaviors(program: Program) -> list[ast.Behavior]:
    """The behaviors whose definitions are checked: the first block of each name."""
    return list(program.behaviors.values())


def valid(text: str) -> bool:
    """False for an identifier the parser already rejected (too long, reserved)."""
    return len(text) <= MAX_IDENT and text not in RESERVED


def _suggest(name: str, candidates: list[str]) -> str | None:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    return close[0] if close else None


def _walk(program: Program, behavior: str, d: ast.Definition) -> DefInfo:
    info = DefInfo(behavior, d)
    members = program.members
    resolve = program.resolve
    env: dict[str, Binder] = {}
    binders = info.binders
    unknown = info.unknown
    channels = info.channels

    def bind(idents: tuple[ast.Ident, ...], kind: str) -> list[tuple[str, Binder | None]]:
        """Bind the names; returns what to restore afterwards."""
        undo: list[tuple[str, Binder | None]] = []
        seen: dict[str, Binder] = {}
        for ident in idents:
            b = Binder(ident, kind, used=not valid(ident.text))  # E0006/E0007 said enough
            if ident.text in seen:
                b.duplicate = True
                seen[ident.text].used = True   # E0102 is enough; no W0101 for the first
            seen[ident.text] = b
            binders.append(b)
            undo.append((ident.text, env.get(ident.text)))
            env[ident.text] = b
        return undo

    def use(ident: ast.Ident) -> Binder | None:
        """Resolve a name occurrence; records it if it is free and unknown."""
        text = ident.text
        b = env.get(text)
        if b is not None:
            b.used = True
            return b
        if text not in members and text not in BROADCAST and valid(text):
            scope = [k for k, v in env.items() if v is not None]
            unknown.append(FreeName(ident, _suggest(text, scope + list(members))))
        return None

    # the stack holds processes to visit and, as lists, bindings to undo
    stack: list[object] = []
    undo_params = bind(d.params, "parameter")
    stack.append(d.body)
    while stack:
        node = stack.pop()
        if isinstance(node, list):               # leaving a scope
            for name, previous in reversed(node):
                if previous is None:
                    env.pop(name, None)
                else:
                    env[name] = previous
            continue
        t = type(node)
        if t is ast.Seq:
            prefix = node.prefix  # type: ignore[attr-defined]
            pt = type(prefix)
            if pt is ast.Output:
                if use(prefix.channel) is None and (prefix.channel.text in members
                                                     or prefix.channel.text in BROADCAST):
                    channels.append(ChannelUse(prefix.channel, "out", prefix))
                for v in prefix.objects:
                    if type(v) is ast.Ident:
                        use(v)
                stack.append(node.body)  # type: ignore[attr-defined]
            elif pt is ast.Input:
                chan = prefix.channel
                bound = use(chan) is not None
                free_member = not bound and chan.text in members
                if not bound and (free_member or chan.text in BROADCAST):
                    channels.append(ChannelUse(chan, "in", prefix))
                if free_member and members[chan.text].kind in OUTPUT_ONLY:
                    # an input on a command is the paper's slip for an output
                    # ('set_ldr<ldr> written set_ldr(ldr)): read its "binders"
                    # as the objects meant, so the slip gets one diagnostic
                    for v in prefix.binders:
                        use(v)
                    stack.append(node.body)  # type: ignore[attr-defined]
                elif prefix.binders:
                    stack.append(bind(prefix.binders, "input"))
                    stack.append(node.body)  # type: ignore[attr-defined]
                else:
                    stack.append(node.body)  # type: ignore[attr-defined]
            else:
                if pt is ast.After:
                    info.timeouts.append(prefix)
                stack.append(node.body)  # type: ignore[attr-defined]
        elif t is ast.Call:
            for v in node.args:  # type: ignore[attr-defined]
                if type(v) is ast.Ident:
                    use(v)
            info.calls.append((node, resolve(behavior, node.name.text)))  # type: ignore[attr-defined,arg-type]
        elif t is ast.Par:
            stack.extend(reversed(node.parts))  # type: ignore[attr-defined]
        elif t is ast.Choice:
            info.choices.append(node)  # type: ignore[arg-type]
            stack.extend(reversed(node.branches))  # type: ignore[attr-defined]
        elif t is ast.Restrict:
            stack.append(bind(node.names, "new"))  # type: ignore[attr-defined]
            stack.append(node.body)  # type: ignore[attr-defined]
        elif t is ast.Match:
            use(node.subject)  # type: ignore[attr-defined]
            for arm in reversed(node.arms):  # type: ignore[attr-defined]
                stack.append(arm.body)
            for arm in node.arms:  # type: ignore[attr-defined]
                if type(arm.pattern) is ast.Ident:
                    use(arm.pattern)
        elif t is ast.Repl:
            info.repls.append(node)  # type: ignore[arg-type]
            stack.append(node.body)  # type: ignore[attr-defined]
        # Nil: nothing
    del undo_params
    return info
