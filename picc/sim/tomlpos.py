"""Where keys sit in a TOML file, for diagnostics (``tomllib`` keeps no positions).

:func:`key_positions` maps a key path — ``("vehicles", 2, "car")``,
``("road", "lanes")``, ``("vehicles", 0, "laws", "f_x")`` — to the line and
column of the key, and a table's path to its header.  It reads the simple
TOML a scenario is written in: ``[table]``, ``[[array]]`` headers, ``key =``
lines and one level of inline tables; anything it cannot place falls back to
the enclosing table.
"""

from __future__ import annotations

import re

Path = tuple[object, ...]
_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"]+)\s*\]\]?")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=")
_INLINE_KEY = re.compile(r"([{,]\s*)([A-Za-z0-9_\-]+)\s*=")


def key_positions(text: str) -> dict[Path, tuple[int, int, int]]:
    """(line, column, length) of every key and table header, by path."""
    out: dict[Path, tuple[int, int, int]] = {}
    counts: dict[tuple[str, ...], int] = {}
    table: Path = ()
    for n, line in enumerate(text.splitlines(), start=1):
        stripped = line.split("#", 1)[0] if '"' not in line else line
        m = _HEADER.match(stripped)
        if m:
            names = tuple(p.strip('"') for p in m.group(2).split("."))
            if m.group(1) == "[[":
                k = counts.get(names, -1) + 1
                counts[names] = k
                table = (*names, k)
            else:
                table = names
            out.setdefault(table, (n, m.start(2) + 1, len(m.group(2))))
            continue
        m = _KEY.match(stripped)
        if not m:
            continue
        key = m.group(1).strip('"')
        path = (*table, key)
        out.setdefault(path, (n, m.start(1) + 1, len(m.group(1))))
        rest = stripped[m.end():]
        if "{" in rest:
            base = m.end()
            for im in _INLINE_KEY.finditer(rest):
                out.setdefault((*path, im.group(2)),
                               (n, base + im.start(2) + 1, len(im.group(2))))
    return out


def locate(positions: dict[Path, tuple[int, int, int]], path: Path) -> tuple[int, int, int]:
    """The position of ``path``, or of its nearest enclosing table; (1, 1, 1) if none."""
    p = tuple(path)
    while p:
        if p in positions:
            return positions[p]
        p = p[:-1]
    return (1, 1, 1)
