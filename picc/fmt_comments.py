"""Comments put back into the printed form of a spec (``picc fmt``).

The parser drops comments; the printer (:mod:`picc.fmt`) tags each line it
prints with the source line of the node it prints.  This module reads the
comments out of the source and places each one:

* an **end-of-line comment** (code before it on its line) ends the printed
  line of the latest node that starts at or before its line: the comment
  after ``param d_x: m = 10.0`` stays after that parameter, and one inside a
  definition that spans several lines ends the definition's single line.
  When a printed line already has one, a further one goes on its own line
  before what follows;
* an **own-line comment** goes, indented like that line, before the printed line of
  the first node that starts after it — before the closing ``}`` (one level
  deeper) when nothing follows it inside its block, at the end of the file
  when nothing follows at all.

A blank line next to a comment in the source is kept (one at most); other
blank lines are the printer's.  End-of-line comments on consecutive lines are
with the same indentation are aligned two columns past the longest of
those lines.  Printing, parsing and
printing again gives the same text.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from picc.fmt import INDENT, Line


@dataclass(frozen=True, slots=True)
class Comment:
    """A ``#`` comment of the source: its line, its text, whether code precedes it."""

    line: int
    text: str
    end_of_line: bool


def comments(source: str) -> list[Comment]:
    """Every comment of ``source`` in order (``#`` inside an import's string is not one)."""
    return _scan(source)[0]


def _scan(source: str) -> tuple[list[Comment], list[int]]:
    """The comments of ``source`` and the lines of its closing braces, in order."""
    found, closing = [], []
    for number, line in enumerate(source.splitlines(), 1):
        in_string = False
        for col, ch in enumerate(line):
            if ch == '"':
                in_string = not in_string
            elif in_string:
                continue
            elif ch == "}":
                closing.append(number)
            elif ch == "#":
                found.append(Comment(number, line[col:].rstrip(), bool(line[:col].strip())))
                break
    return found, closing


def _brace_keys(lines: list[Line], closing: list[int]) -> list[Line]:
    """The closing lines keyed by the source line of their ``}``.

    Only blocks have braces (processes use none), so the k-th ``}`` of the
    source closes the block the k-th closing line prints.
    """
    closers = [k for k, (_, closes, _) in enumerate(lines) if closes]
    if len(closers) != len(closing):
        return lines
    fixed = list(lines)
    for k, line in zip(closers, closing):
        fixed[k] = (line, True, lines[k][2])
    return fixed


def _blank_lines(source: str) -> set[int]:
    return {n for n, line in enumerate(source.splitlines(), 1) if not line.strip()}


def with_comments(lines: list[Line], source: str) -> str:
    """The printed ``lines`` with the comments of ``source`` put back, ending in a newline."""
    found, closing = _scan(source)
    if not found:
        return "\n".join(text for _, _, text in lines) + "\n" if lines else ""
    lines = _brace_keys(lines, closing)
    blank = _blank_lines(source)
    # node lines in source order; a closing brace counts from its own line
    keys = sorted((key, index) for index, (key, _, _) in enumerate(lines) if key > 0)
    key_lines = [k for k, _ in keys]
    trailing: dict[int, str] = {}            # printed line -> its end-of-line comment
    before: dict[int, list[Comment]] = {}    # printed line -> own-line comments before it
    at_end: list[Comment] = []

    def own_line(c: Comment) -> None:
        k = bisect.bisect_right(key_lines, c.line)
        if k == len(keys):
            at_end.append(c)
        else:
            before.setdefault(keys[k][1], []).append(c)

    for c in found:
        if c.end_of_line:
            k = bisect.bisect_right(key_lines, c.line) - 1
            # the first printed line among those of the latest starting node
            while k > 0 and key_lines[k - 1] == key_lines[k]:
                k -= 1
            target = keys[k][1] if k >= 0 else None
            if target is not None and target not in trailing:
                trailing[target] = c.text
                continue
        own_line(c)

    out: list[str] = []
    eol: list[int] = []                      # indices in out carrying an end-of-line comment

    def emit_group(group: list[Comment], indent: str, next_key: int | None) -> None:
        if group and group[0].line - 1 in blank and out and out[-1] != "" \
                and not out[-1].endswith("{"):
            out.append("")
        for prev, c in zip([None, *group], group):
            if prev is not None and any(n in blank for n in range(prev.line + 1, c.line)):
                out.append("")
            out.append(indent + c.text)
        last = group[-1]
        if next_key is not None and last.line + 1 in blank and last.line + 1 < next_key:
            out.append("")

    for index, (key, closes, text) in enumerate(lines):
        group = before.get(index)
        if group:
            depth = len(text) - len(text.lstrip(" "))
            emit_group(group, " " * depth + (INDENT if closes else ""), key)
        if text == "" and out and out[-1] == "":
            continue
        if index in trailing:
            eol.append(len(out))
            out.append(text + "\0" + trailing[index])
        else:
            out.append(text)
    if at_end:
        emit_group(at_end, "", None)
    while out and out[-1] == "":
        out.pop()
    return "\n".join(_align(out, eol)) + "\n"


def _align(out: list[str], eol: list[int]) -> list[str]:
    """Runs of consecutive lines with end-of-line comments, comments aligned."""
    marked = set(eol)
    result = list(out)
    k = 0
    while k < len(out):
        if k not in marked:
            k += 1
            continue
        run = [k]
        while run[-1] + 1 in marked and _indent(out[run[-1] + 1]) == _indent(out[k]):
            run.append(run[-1] + 1)
        width = max(len(out[j].split("\0")[0]) for j in run)
        for j in run:
            code, text = out[j].split("\0", 1)
            result[j] = f"{code.ljust(width)}  {text}"
        k = run[-1] + 1
    return result


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))
