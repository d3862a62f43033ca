"""The verifier (docs/verifier.md).  Its inner loop runs compiled where
``setup.py`` built it and the build is of the sources as they are
(:mod:`picc.verify._native`), and interpreted otherwise."""

from picc.verify._native import install as _install

_install()
