"""How the simulator's kernels (:mod:`picc.sim._kernels`) are compiled.

Two ways, the same source and the same machine arithmetic (no fast-math):

* **ahead of time**, when the package is built (``setup.py`` calls
  :func:`build_aot`): numba's ``pycc`` turns the kernels into an ordinary
  extension module, ``picc/sim/_kernels_aot_<stamp>``, that imports without
  numba; ``<stamp>`` is a hash of the kernels' source, so an edited source
  never runs stale machine code;
* **just in time**, when that module is missing or stale (a build without a C
  compiler, a kernel edited in a checkout): numba compiles each kernel on its
  first call and caches the machine code in the user's cache directory
  (``NUMBA_CACHE_DIR``, by default ``$XDG_CACHE_HOME/picc/numba``, i.e.
  ``~/.cache/picc/numba``), so only the first run pays for it.

:func:`kernel` marks a kernel; the ones with a signature are exported from the
ahead-of-time module (the others are helpers they call).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

SOURCE = Path(__file__).with_name("_kernels.py")
SIGNATURES: dict[str, str] = {}


def stamp() -> str:
    """A hash of the kernels' source (names the ahead-of-time module)."""
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]


def aot_name() -> str:
    return f"_kernels_aot_{stamp()}"


def cache_dir() -> str:
    """Where the just-in-time kernels' machine code is cached."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "picc", "numba")


def _numba() -> Any:
    # numba reads NUMBA_CACHE_DIR when it is first imported: a user-wide cache
    # instead of the package's own __pycache__ (read-only in a system install)
    os.environ.setdefault("NUMBA_CACHE_DIR", cache_dir())
    import numba
    return numba


def kernel(signature: str | None = None) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(cache=True)``; a ``signature`` exports the kernel ahead of time."""
    def mark(f: Callable[..., Any]) -> Any:
        if signature is not None:
            SIGNATURES[f.__name__] = signature
        return _numba().njit(cache=True)(f)
    return mark


def build_aot(output_dir: str) -> str:
    """Compile the exported kernels into ``output_dir``; returns the file written."""
    from numba.pycc import CC

    from picc.sim import _kernels
    name = aot_name()
    for old in Path(output_dir).glob("_kernels_aot_*"):
        if not old.name.startswith(name + "."):
            old.unlink()                      # a build of an older source
    cc = CC(name)
    cc.output_dir = output_dir
    cc.verbose = False
    for fn, sig in SIGNATURES.items():
        cc.export(fn, sig)(getattr(_kernels, fn).py_func)
    cc.compile()
    return os.path.join(output_dir, cc.output_file)
