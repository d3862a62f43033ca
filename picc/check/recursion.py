"""E0111: recursion with no prefix before it (``A = A``, ``A = B || A``, ``A = B, B = A``).

A definition that can reach a call of itself through ``||``, ``+``, ``new``,
match arms and calls, without passing a prefix, unfolds forever without doing
anything.  Each such cycle (a strongly connected component of the unguarded
call graph) is reported once, at the call that leaves its first definition.
"""

from __future__ import annotations

from collections import deque

from picc.check.heads import Key, heads
from picc.check.model import Program
from picc.diagnostics import Diagnostics, Note
from picc.syntax.parser import no_gc


def _components(nodes: list[Key], edges: dict[Key, list[Key]]) -> list[list[Key]]:
    """Tarjan's strongly connected components, iteratively."""
    index: dict[Key, int] = {}
    low: dict[Key, int] = {}
    on_stack: set[Key] = set()
    stack: list[Key] = []
    out: list[list[Key]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work: list[tuple[Key, int]] = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on_stack.add(v)
            succ = edges.get(v, [])
            if i < len(succ):
                work.append((v, i + 1))
                w = succ[i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            # all successors done: fold in the low links of the tree children
            for w in succ:
                if w in on_stack:
                    low[v] = min(low[v], low[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def run(program: Program, diags: Diagnostics) -> None:
    with no_gc():       # Tarjan allocates a tuple per edge; see picc.syntax.parser.no_gc
        _run(program, diags)


def _run(program: Program, diags: Diagnostics) -> None:
    h = heads(program)
    order = list(h.unguarded)
    position = {k: i for i, k in enumerate(order)}
    edges = {k: [t for _, t in calls] for k, calls in h.unguarded.items()}
    for comp in _components(order, edges):
        members = set(comp)
        first = min(comp, key=position.__getitem__)
        if len(comp) == 1 and first not in edges.get(first, ()):
            continue
        call = next(c for c, t in h.unguarded[first] if t in members)
        path = _cycle(first, edges, members)
        names = [name for _, name in path]
        if len(names) > 8:
            names = [*names[:4], f"... {len(names) - 6} more ...", *names[-2:]]
        shown = " -> ".join(names)
        where = program.definitions[first[0]][first[1]]
        diags.error("E0111", f"`{first[1]}` recurs with no prefix before the recursive call "
                    f"({shown}); put an input, an output or `tau` before it",
                    call.name.span, Note(f"`{first[1]}` is defined here", where.name.span))


def _cycle(start: Key, edges: dict[Key, list[Key]], members: set[Key]) -> list[Key]:
    """A shortest cycle from ``start`` back to itself inside one component."""
    parent: dict[Key, Key] = {}
    queue = deque([start])
    while queue:
        v = queue.popleft()
        for w in edges.get(v, ()):
            if w not in members:
                continue
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                return [start, *reversed(path[:-1]), start] if v != start else [start, start]
            if w not in parent:
                parent[w] = v
                queue.append(w)
    return [start, start]


