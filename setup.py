"""Build hook: two things are compiled ahead of time with the package.

* the simulator's kernels (numba's pycc, :func:`picc.sim._jit.build_aot`), so
  that neither the first run after installing nor any later run waits for
  numba; without numba or a C compiler they are compiled just in time on
  first use (and cached in the user's cache directory);
* the verifier's inner loop (mypyc, :mod:`picc.verify._native`): without mypyc
  or a C compiler, or after its sources were edited, the verifier runs the
  same modules interpreted.

Everything else is declared in pyproject.toml."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from picc.sim import _jit  # stdlib only at import
from picc.verify import _native  # stdlib only at import

KERNELS = f"picc.sim.{_jit.aot_name()}"


def verifier_extensions(stamp: str, build_temp: str) -> list[Extension]:
    """mypyc's extensions for the verifier's modules, the per-module ones
    renamed into picc/verify/_native (see there)."""
    from mypyc.build import mypycify

    paths = [f"picc/verify/{m}.py" for m in _native.MODULES]
    exts = mypycify(paths, opt_level="3", debug_level="0", group_name=_native.group_name(stamp),
                    target_dir=os.path.join(build_temp, "mypyc"))
    for e in exts:
        short = e.name.rsplit(".", 1)[1]
        if short in _native.MODULES:
            e.name = f"{_native.PACKAGE}._native.{short}"
    return exts


class BuildKernels(build_ext):
    def run(self) -> None:
        super().run()
        self.build_verifier()

    def build_verifier(self) -> None:
        """The verifier's modules with mypyc; any failure leaves them interpreted."""
        folder = Path(self.get_ext_fullpath("picc.verify._native.x")).parent
        folder.mkdir(parents=True, exist_ok=True)
        _native.clean(folder)
        try:
            record = _native.record()
            for ext in verifier_extensions(record["stamp"], self.build_temp):
                # what build_ext.finalize_options sets on the extensions it is given
                ext._full_name = ext.name
                ext._links_to_dynamic = ext._needs_stub = False
                ext._file_name = self.get_ext_filename(ext.name)
                super().build_extension(ext)
        except BaseException as e:  # mypyc (it exits on errors) or the compiler missing or failing
            if isinstance(e, KeyboardInterrupt):
                raise
            _native.clean(folder)
            print(f"picc: the verifier's modules not compiled ({type(e).__name__}: {e}); "
                  "they run interpreted", file=sys.stderr)
            return
        (folder / _native.BUILD).write_text(json.dumps(record, indent=1) + "\n")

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
