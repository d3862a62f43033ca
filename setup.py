"""Build hook: the simulator's kernels are compiled ahead of time with the
package (numba's pycc, :func:`picc.sim._jit.build_aot`), so that neither the
first run after installing nor any later run waits for numba.  Everything
else is declared in pyproject.toml.  Without numba or a C compiler at build
time the package still builds; the kernels are then compiled just in time
on first use (and cached in the user's cache directory)."""

from __future__ import annotations

import os
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from picc.sim import _jit  # stdlib only at import

KERNELS = f"picc.sim.{_jit.aot_name()}"


class BuildKernels(build_ext):
    def build_extension(self, ext: Extension) -> None:
        if ext.name != KERNELS:
            super().build_extension(ext)
            return
        out_dir = os.path.dirname(self.get_ext_fullpath(ext.name))
        os.makedirs(out_dir, exist_ok=True)
        try:
            _jit.build_aot(out_dir)
        except Exception as e:  # noqa: BLE001 - any failure leaves the JIT path
            print(f"picc: kernels not compiled ahead of time ({type(e).__name__}: {e}); "
                  "numba compiles them on first use instead", file=sys.stderr)


setup(ext_modules=[Extension(KERNELS, sources=[])], cmdclass={"build_ext": BuildKernels})
