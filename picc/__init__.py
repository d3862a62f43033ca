"""picc: the π-calculus controller compiler.

Reads behaviour specs written in π-calculus (with ω-calculus broadcast) and
hybrid-automaton descriptions of each vehicle's modes, checks them, and
generates Python controller modules with a CAN interface layer.
"""

from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["__version__"]
