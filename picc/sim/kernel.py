"""The simulator's compiled kernels (source: :mod:`picc.sim._kernels`).

The ahead-of-time module built with the package when it is there and matches
the source, else numba's just-in-time compilation with a user-wide cache (see
:mod:`picc.sim._jit`).  Both run the same arithmetic: a run's trace is the
same bit for bit either way.  :data:`BACKEND` says which is in use.
"""

from __future__ import annotations

import importlib
from typing import Any

from picc.sim import _jit

_mod: Any
try:
    _mod = importlib.import_module(f"picc.sim.{_jit.aot_name()}")
    BACKEND = "aot"
except ImportError:
    from picc.sim import _kernels as _mod
    BACKEND = "jit"

advance = _mod.advance
scan = _mod.scan
sense = _mod.sense
targets = _mod.targets
pid = _mod.pid
cruise = _mod.cruise
lane = _mod.lane
near_pairs = _mod.near_pairs
record = _mod.record
law_inputs = _mod.law_inputs
command = _mod.command
longitudinal = _mod.longitudinal
actuate = _mod.actuate
act = _mod.act
mpc_terms = _mod.mpc_terms
mpc_solve = _mod.mpc_solve
