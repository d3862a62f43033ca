"""Shared fixtures: the generated controllers are compiled into a private cache."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    mp = pytest.MonkeyPatch()
    mp.setenv("PICC_CACHE_DIR", str(tmp_path_factory.mktemp("picc-cache")))
    yield
    mp.undo()
