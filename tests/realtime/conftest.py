"""The generated controllers are compiled into a private cache (the simulator
tests' fixture), shared with the ``picc run`` processes the tests start: they
inherit the environment."""

from tests.sim.conftest import _private_cache  # noqa: F401 - the autouse fixture
