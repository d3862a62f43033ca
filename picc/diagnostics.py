"""Diagnostics as data, rendered one way.

Every stage of picc reports problems as :class:`Diagnostic` values collected in
a :class:`Diagnostics` list rather than raising, so that one run reports every
error it can find.  They render as::

    path:line:col: error[CODE]: message
       |
    12 |     Wait(y) = y . 'merge_done
       |               ^

Codes are stable; each has an entry in ``docs/diagnostics.md`` and at least one
test case in ``tests/corpus``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file; lines and columns start at 1, ``end`` is exclusive."""

    path: str
    line: int
    column: int
    end_line: int
    end_column: int

    def to(self, other: Span) -> Span:
        """The span from the start of this one to the end of ``other``."""
        return Span(self.path, self.line, self.column, other.end_line, other.end_column)

    def __str__(self) -> str:
        return f"{self.path}:{self.line}:{self.column}"


NO_SPAN = Span("<picc>", 1, 1, 1, 1)


class Severity(str, Enum):
    """How bad a diagnostic is: errors stop compilation, warnings and notes do not."""

    ERROR = "error"
    WARNING = "warning"
    NOTE = "note"


@dataclass(frozen=True, slots=True)
class Note:
    """A secondary message, optionally pointing at another place in the source."""

    message: str
    span: Span | None = None


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One problem found in an input: a stable code, a message and where it is."""

    code: str
    severity: Severity
    message: str
    span: Span
    notes: tuple[Note, ...] = ()

    @property
    def is_error(self) -> bool:
        return self.severity is Severity.ERROR

    def to_json(self) -> dict[str, object]:
        return {
            "code": self.code,
            "severity": self.severity.value,
            "message": self.message,
            "path": self.span.path,
            "line": self.span.line,
            "column": self.span.column,
            "end_line": self.span.end_line,
            "end_column": self.span.end_column,
            "notes": [
                {"message": n.message, **({"path": n.span.path, "line": n.span.line,
                                           "column": n.span.column} if n.span else {})}
                for n in self.notes
            ],
        }


@dataclass
class Diagnostics:
    """An ordered collection that stages append to; never raises."""

    items: list[Diagnostic] = field(default_factory=list)

    def error(self, code: str, message: str, span: Span, *notes: Note) -> Diagnostic:
        d = Diagnostic(code, Severity.ERROR, message, span, tuple(notes))
        self.items.append(d)
        return d

    def warning(self, code: str, message: str, span: Span, *notes: Note) -> Diagnostic:
        d = Diagnostic(code, Severity.WARNING, message, span, tuple(notes))
        self.items.append(d)
        return d

    def extend(self, other: Iterable[Diagnostic]) -> None:
        self.items.extend(other)

    @property
    def has_errors(self) -> bool:
        return any(d.is_error for d in self.items)

    def errors(self) -> list[Diagnostic]:
        return [d for d in self.items if d.is_error]

    def sorted(self) -> list[Diagnostic]:
        """Diagnostics in source order (path, line, column), stable otherwise."""
        return sorted(self.items, key=lambda d: (d.span.path, d.span.line, d.span.column))

    def __iter__(self) -> Iterator[Diagnostic]:
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)


# The one line-splitting rule of picc's front end (specs, scenarios, logs): a
# line ends at LF, CRLF or a lone CR, and nowhere else.  Form feed, vertical
# tab, the information separators U+001C-U+001E, NEL and U+2028/U+2029 are
# not line ends (``str.splitlines`` would split there); the lexer counts
# lines by the same rule (``normalize_line_ends`` turns a lone CR into LF, one
# character for one, so offsets and columns do not move).
LINE_END = re.compile(r"\r\n|\r|\n")
_LONE_CR = re.compile(r"\r(?!\n)")


def split_lines(text: str) -> list[str]:
    """``text``'s lines by :data:`LINE_END`, without their ends; a final line
    end does not start another line (as ``str.splitlines``)."""
    lines = LINE_END.split(text)
    if lines[-1] == "":
        lines.pop()
    return lines


def normalize_line_ends(text: str) -> str:
    """Lone CRs as LF (the same length): what the lexer and TOML reader see."""
    return _LONE_CR.sub("\n", text) if "\r" in text else text


def line_col(text: str, offset: int) -> tuple[int, int]:
    """Line and column (from 1) of ``offset`` in ``text``, lines by :data:`LINE_END`."""
    head = normalize_line_ends(text[:offset])
    line = head.count("\n") + 1
    return line, offset - (head.rfind("\n") + 1) + 1


class SourceMap:
    """The text of every file a run read, for rendering source lines under diagnostics."""

    def __init__(self) -> None:
        self._lines: dict[str, list[str]] = {}

    def add(self, path: str, text: str) -> None:
        self._lines[path] = split_lines(text)

    def paths(self) -> list[str]:
        """The files read, in the order they were added."""
        return list(self._lines)

    def lines(self, path: str) -> list[str]:
        """``path``'s lines (empty if it was not read)."""
        return list(self._lines.get(path, ()))

    def line_count(self, path: str) -> int | None:
        """How many lines ``path`` has (None if it was not read)."""
        lines = self._lines.get(path)
        return None if lines is None else len(lines)

    def line(self, path: str, number: int) -> str | None:
        lines = self._lines.get(path)
        if lines is None or not 1 <= number <= len(lines):
            return None
        return lines[number - 1]


MAX_SHOWN_LINE = 200  # characters of a source line shown under a diagnostic

# Characters a terminal would not show as one column where they stand: control
# characters (a tab is shown as one space), line and paragraph separators, and
# the bidirectional overrides that could make the shown line lie about its
# order.  Each is shown as U+FFFD, so the caret stays under its column.
_UNSHOWABLE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def _showable(text: str) -> str:
    return _UNSHOWABLE.sub("\ufffd", text.expandtabs(1))


def render(d: Diagnostic, sources: SourceMap | None = None) -> str:
    """``path:line:col: severity[CODE]: message``, the source line and a caret."""
    head = f"{d.span}: {d.severity.value}[{d.code}]: {d.message}"
    out = [head]
    text = sources.line(d.span.path, d.span.line) if sources else None
    if text is not None:
        gutter = str(d.span.line)
        pad = " " * len(gutter)
        start = max(d.span.column - 1, 0)
        if d.span.end_line == d.span.line:
            width = max(d.span.end_column - d.span.column, 1)
        else:
            width = max(len(text) - start, 1)
        # keep very long lines readable: show a window around the span
        offset = 0
        if len(text) > MAX_SHOWN_LINE:
            offset = max(0, start - MAX_SHOWN_LINE // 2)
            text = text[offset:offset + MAX_SHOWN_LINE]
        width = min(width, max(len(text) - (start - offset), 1))
        out.append(f"{pad} |")
        out.append(f"{gutter} | {_showable(text)}")
        out.append(f"{pad} | {' ' * (start - offset)}{'^' * width}")
    for note in d.notes:
        where = f" ({note.span})" if note.span else ""
        out.append(f"  = note: {note.message}{where}")
    return "\n".join(out)


def render_all(diags: Iterable[Diagnostic], sources: SourceMap | None = None) -> str:
    return "\n".join(render(d, sources) for d in diags)


def to_json(diags: Iterable[Diagnostic]) -> str:
    return json.dumps([d.to_json() for d in diags], indent=2)
