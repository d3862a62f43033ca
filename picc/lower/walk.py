"""Iterating over the processes of a definition body (no recursion, so deep
specs do not exhaust the stack)."""

from __future__ import annotations

from collections.abc import Iterator

from picc.syntax import ast


def children(proc: ast.Process) -> tuple[ast.Process, ...]:
    """The immediate sub-processes of ``proc``, in source order."""
    if isinstance(proc, ast.Seq):
        return (proc.body,)
    if isinstance(proc, ast.Par):
        return proc.parts
    if isinstance(proc, ast.Choice):
        return proc.branches
    if isinstance(proc, (ast.Repl, ast.Restrict)):
        return (proc.body,)
    if isinstance(proc, ast.Match):
        return tuple(a.body for a in proc.arms)
    return ()


def processes(root: ast.Process) -> Iterator[ast.Process]:
    """Every process under ``root``, ``root`` first, depth first in source order."""
    stack = [root]
    while stack:
        proc = stack.pop()
        yield proc
        stack.extend(reversed(children(proc)))
