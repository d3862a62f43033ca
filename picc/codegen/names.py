"""Turning spec identifiers and text into safe pieces of Python source.

Spec text reaches generated code in three ways only:

* as **string literals**, through :func:`literal` (``repr``, so quotes,
  backslashes and newlines are escaped);
* in **comments**, through :func:`comment`, which keeps printable ASCII and
  escapes everything else (no newline, carriage return, form feed or other
  line break can end the comment early);
* in **Python identifiers** (module and function names), through
  :class:`Namer`, which keeps ``[a-z0-9_]``, adds a fixed prefix
  (``behavior_``, ``automaton_``, ``guard_``) and numbers clashes, so no spec
  name can become a keyword, a builtin, a dunder or a runtime name.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import keyword
import os
import re
import sys

MAX_COMMENT = 96          # characters of spec text in one comment
# Generated identifiers (and so module file names) are at most this long: a
# longer spec name is cut and keeps a hash of the whole name, so every name
# the front end accepts gives a file name the file system takes (255 bytes).
MAX_IDENT = 64


def bounded(name: str, limit: int = MAX_IDENT) -> str:
    """``name`` if it is at most ``limit`` characters, else its head and a
    hash of all of it (stable: the same name, the same identifier)."""
    if len(name) <= limit:
        return name
    digest = hashlib.sha256(name.encode()).hexdigest()[:8]
    return f"{name[: limit - 9].rstrip('_')}_{digest}"


def literal(value: object) -> str:
    """A Python literal for a str, bool, int, float or None (floats by repr)."""
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, float):
        text = repr(value)
        if text in ("inf", "-inf", "nan"):
            return f"float({text!r})"
        return text
    if isinstance(value, str):
        return repr(value)
    raise TypeError(f"no literal for {type(value).__name__}")


def comment(text: str, limit: int = MAX_COMMENT) -> str:
    """``text`` made safe to follow ``#``: printable ASCII only, the rest escaped,
    cut at ``limit`` characters with ``...``."""
    out = []
    for ch in text:
        code = ord(ch)
        if 0x20 <= code < 0x7F and ch != "\\":
            out.append(ch)
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\t":
            out.append(" ")
        elif code < 0x100:
            out.append(f"\\x{code:02x}")
        elif code < 0x10000:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    safe = "".join(out).strip()
    if len(safe) > limit:
        safe = safe[: limit - 3].rstrip() + "..."
    return safe


def snake(name: str) -> str:
    """``MakeSpace`` -> ``make_space``, ``Rcv_Ldr`` -> ``rcv_ldr``; only ``[a-z0-9_]``."""
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name)
    s = re.sub(r"[^A-Za-z0-9_]", "_", s).lower()
    s = re.sub(r"_+", "_", s).strip("_")
    return s or "x"


class Namer:
    """Allocates distinct Python identifiers ``<prefix><snake(name)>`` within one scope."""

    def __init__(self, reserved: set[str] | None = None) -> None:
        self.taken: set[str] = set(reserved or ())

    def name(self, prefix: str, spec_name: str) -> str:
        if not prefix or not prefix[0].isalpha():
            raise ValueError("a prefix starting with a letter keeps names safe")
        base = bounded(prefix + snake(spec_name), MAX_IDENT - 4)   # room for a clash number
        candidate, n = base, 1
        while candidate in self.taken or keyword.iskeyword(candidate):
            n += 1
            candidate = f"{base}_{n}"
        self.taken.add(candidate)
        return candidate


def package_name(stem: str) -> str:
    """A Python package name for a spec's file stem: ``platoon``, ``my_spec``,
    ``spec_2lanes`` — never a keyword, a standard-library module, ``picc`` or
    any other module importable here (``can.pi`` gives ``spec_can``, not a
    ``can`` that would shadow python-can), never empty, never starting with a
    digit, at most :data:`MAX_IDENT` characters."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", stem).lower().strip("_") or "spec"
    if s[0].isdigit():
        s = "spec_" + s
    if keyword.iskeyword(s) or s in sys.stdlib_module_names or s == "picc" \
            or shadowed(s) is not None:
        s = "spec_" + s
    return bounded(s)


def shadowed(name: str) -> str | None:
    """Where an importable top-level module ``name`` lives (a built-in, or a
    folder of ``sys.path``), if a package of that name would shadow one; None
    if none does.  The current folder and packages picc generated itself do
    not count: recompiling a spec keeps its package's name."""
    if name in sys.builtin_module_names:
        return "built into Python"
    cwd = os.getcwd()
    path = [p for p in sys.path if p and os.path.abspath(p) != cwd]
    try:
        found = importlib.machinery.PathFinder.find_spec(name, path)
    except (ImportError, ValueError, OSError):
        return None
    if found is None:
        return None
    where = found.origin or next(iter(found.submodule_search_locations or [""]))
    init = where if where.endswith("__init__.py") else os.path.join(where, "__init__.py")
    try:
        with open(init, encoding="utf-8") as f:
            if f.readline().startswith("# generated by picc "):
                return None
    except (OSError, UnicodeDecodeError):
        pass
    return where or "sys.path"


def valid_package(name: str) -> bool:
    """Whether ``name`` can be the generated package (an identifier, no keyword, no dunder)."""
    return (name.isidentifier() and name.isascii() and not keyword.iskeyword(name)
            and not name.startswith("__") and name not in sys.stdlib_module_names
            and name != "picc" and len(name) <= MAX_IDENT)
