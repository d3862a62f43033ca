"""How each process starts once calls are unfolded; shared by the guard checks.

Not a check itself.  A process's *head kinds* are what its first step can be:
``input``, ``output``, ``tau``, ``after`` (a prefix), ``match``, ``par`` (a parallel
composition), ``repl`` (a replication) or ``nil`` (``0``).  A choice has the
kinds of all its branches, ``(new x) P`` those of P, and a call those of the
definition it unfolds to.  Kinds of definitions are computed once for the
whole program by propagation over the call graph (linear in its size; no
recursion, so long call chains are fine).  An unresolved call, or one in a
cycle with no prefix, contributes no kind: the calls and recursion checks
report those.

:func:`unguarded_calls` lists the calls a definition reaches before any prefix
(through ``||``, ``+``, ``new``, match arms and calls) -- the edges along
which recursion with no prefix before it is found.
"""

from __future__ import annotations

from dataclasses import dataclass

from picc.check.model import Program
from picc.check.walk import analyse
from picc.syntax import ast
from picc.syntax.parser import no_gc

Key = tuple[str, str]   # (behavior, definition name)

DESCRIBE = {
    "input": "an input",
    "output": "an output",
    "tau": "`tau`",
    "after": "`after(t)`",
    "match": "a match",
    "par": "a parallel composition",
    "repl": "a replication",
    "nil": "`0`",
}


@dataclass(slots=True)
class Heads:
    """Head kinds per definition and the unguarded call edges."""

    kinds: dict[Key, frozenset[str]]
    # per definition: (call, target key) reached before any prefix
    unguarded: dict[Key, list[tuple[ast.Call, Key]]]
    resolved: dict[int, Key | None]        # id(call) -> target
    program: Program

    def kinds_of(self, behavior: str, p: ast.Process) -> frozenset[str]:
        """The head kinds of a process written inside ``behavior``."""
        out: set[str] = set()
        stack: list[ast.Process] = [p]
        while stack:
            node = stack.pop()
            t = type(node)
            if t is ast.Seq:
                out.add(_prefix_kind(node.prefix))  # type: ignore[union-attr]
            elif t is ast.Choice:
                stack.extend(node.branches)  # type: ignore[union-attr]
            elif t is ast.Restrict:
                stack.append(node.body)  # type: ignore[union-attr]
            elif t is ast.Call:
                target = self.program.resolve(behavior, node.name.text)  # type: ignore[union-attr]
                if target is not None:
                    out |= self.kinds.get((target[0], target[1].name.text), frozenset())
            else:
                out.add(_KIND[t])
        return frozenset(out)


_KIND = {ast.Par: "par", ast.Repl: "repl", ast.Match: "match", ast.Nil: "nil"}


def _prefix_kind(prefix: ast.Prefix) -> str:
    if isinstance(prefix, ast.Input):
        return "input"
    if isinstance(prefix, ast.Output):
        return "output"
    if isinstance(prefix, ast.After):
        return "after"
    return "tau"


_cache: list[tuple[Program, Heads]] = []


def heads(program: Program) -> Heads:
    """Head kinds of every definition of ``program`` (cached for the last one)."""
    if _cache and _cache[0][0] is program:
        return _cache[0][1]
    with no_gc():
        result = _compute(program)
    _cache[:] = [(program, result)]
    return result


def _compute(program: Program) -> Heads:
    direct: dict[Key, set[str]] = {}
    head_edges: dict[Key, list[Key]] = {}
    unguarded: dict[Key, list[tuple[ast.Call, Key]]] = {}
    resolved: dict[int, Key | None] = {}
    for info in analyse(program).defs:
        key = (info.behavior, info.definition.name.text)
        if key in direct:          # a duplicate definition: the first one counts
            continue
        kinds: set[str] = set()
        hedges: list[Key] = []
        uedges: list[tuple[ast.Call, Key]] = []
        # (process, still in head position?) -- par and match arms end the head
        stack: list[tuple[ast.Process, bool]] = [(info.definition.body, True)]
        while stack:
            node, head = stack.pop()
            t = type(node)
            if t is ast.Seq:
                if head:
                    kinds.add(_prefix_kind(node.prefix))  # type: ignore[union-attr]
            elif t is ast.Choice:
                stack.extend((b, head) for b in node.branches)  # type: ignore[union-attr]
            elif t is ast.Restrict:
                stack.append((node.body, head))  # type: ignore[union-attr]
            elif t is ast.Par:
                if head:
                    kinds.add("par")
                stack.extend((q, False) for q in node.parts)  # type: ignore[union-attr]
            elif t is ast.Match:
                if head:
                    kinds.add("match")
                stack.extend((a.body, False) for a in node.arms)  # type: ignore[union-attr]
            elif t is ast.Call:
                target = program.resolve(info.behavior, node.name.text)  # type: ignore[union-attr]
                tkey = (target[0], target[1].name.text) if target else None
                resolved[id(node)] = tkey
                if tkey is not None:
                    uedges.append((node, tkey))  # type: ignore[arg-type]
                    if head:
                        hedges.append(tkey)
            elif head:
                kinds.add(_KIND[t])
        direct[key] = kinds
        head_edges[key] = hedges
        unguarded[key] = uedges
    # propagate kinds backwards along head edges until nothing changes; each
    # definition's set grows at most len(DESCRIBE) times, so this is linear
    callers: dict[Key, list[Key]] = {}
    for src, targets in head_edges.items():
        for dst in targets:
            callers.setdefault(dst, []).append(src)
    work = [k for k, v in direct.items() if v]
    while work:
        k = work.pop()
        ks = direct[k]
        for caller in callers.get(k, ()):
            mine = direct[caller]
            if not ks <= mine:
                mine |= ks
                work.append(caller)
    final = {k: frozenset(v) for k, v in direct.items()}
    return Heads(final, unguarded, resolved, program)
