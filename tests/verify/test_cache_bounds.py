"""The explorer's and the canonical form's caches are bounded: each is
cleared when it reaches its size.  Clearing them must change nothing but the
speed: with every bound set to a few entries (so that they are cleared again
and again, the per-vehicle-id lists beside the dictionaries with them), the
search explores the same states in the same order, with the same parents,
transitions and verdicts.  The bounds are constants the compiled modules
inline, so the explorations run interpreted, in a process of their own."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from .helpers import LOCKED, PLATOON, ROOT

CASES = [
    (PLATOON, "Leader, Follower x2, Joiner@2, Joiner@3"),
    (LOCKED, "Leader, Follower x2, Joiner@2, Joiner@3"),
]

_BOUNDS = {
    "Explorer": ("_FACTS_MAX", "_COUNTS_MAX", "_LOCAL_MAX", "_VPLANS_MAX", "_MAY_MAX"),
    "Canon": ("_OUTS_MAX", "_VALUES_MAX", "_EPHEMERAL_MAX"),
}

_CODE = """
import json, sys
from picc.verify import _native, explore, state
from tests.verify.test_native import digest
small = sys.argv[1] == "small"
bounds = json.loads(sys.argv[2])
if small:
    for cls, names in (("Explorer", bounds["Explorer"]), ("Canon", bounds["Canon"])):
        owner = explore.Explorer if cls == "Explorer" else state.Canon
        for name in names:
            setattr(owner, name, 3)
    state._CACHE_MAX = 3
cases = [(p, i, "", {}) for p, i in json.loads(sys.argv[3])]
print(json.dumps([_native.status()[0], digest(cases)]))
"""


def _run(mode: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", _CODE, mode, json.dumps(_BOUNDS),
                          json.dumps(CASES)], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "PICC_NATIVE": "0"}, timeout=300, check=True)
    compiled, digests = json.loads(out.stdout)
    assert compiled is False
    return digests


def test_caches_cleared_all_the_time_explore_the_same() -> None:
    small, default = _run("small"), _run("default")
    assert len(small) == len(CASES)
    assert small == default
