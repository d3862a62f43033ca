"""Checking a path before reading it, without ever raising: a missing file, a
folder, a pipe or device (reading could block forever), a name longer than
the file system allows are diagnostics (F00xx, docs/diagnostics.md) for
every command that reads a file."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path


def cache_root() -> Path:
    """picc's cache folder (compiled controllers, the parser's tables, SUMO
    networks): ``$PICC_CACHE_DIR``, else ``$XDG_CACHE_HOME/picc``, else
    ``~/.cache/picc``.  Everything in it can be deleted at any time."""
    env = os.environ.get("PICC_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "picc"


# file errors that are usage errors: the commands exit with 2 for them
USAGE_CODES = frozenset({"F0001", "F0008"})


def path_problem(path: str, what: str = "a .pi spec") -> tuple[str, str] | None:
    """Why ``path`` cannot name a spec to read, as ``(code, message)``; None if it can.
    Never raises: a name longer than the system allows, a path through a file,
    a loop of links are problems like a missing file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "F0001", "no such file"
    except OSError as e:
        if e.errno == errno.ENAMETOOLONG:
            return "F0008", (f"the path is too long for this system ({len(os.fsencode(path))} "
                             f"bytes; at most {_name_max(path)} in one name and "
                             f"{_path_max()} in all)")
        if e.errno == errno.ENOTDIR:
            return "F0001", "no such file (a part of the path is not a folder)"
        return "F0003", f"cannot read the file: {e.strerror or e}"
    except ValueError:                     # an embedded NUL
        return "F0008", "the path contains a NUL character"
    if stat.S_ISDIR(st.st_mode):
        return "F0002", f"is a directory, not {what}"
    if not stat.S_ISREG(st.st_mode):       # a FIFO, socket or device: reading could block forever
        return "F0007", ("is not a regular file (a pipe, socket or device); "
                         f"picc reads {what.split(' ', 1)[1]}s from files")
    return None


def _name_max(path: str) -> int:
    try:
        return os.pathconf(os.path.dirname(path) or ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _path_max() -> int:
    try:
        return os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError):
        return 4096
