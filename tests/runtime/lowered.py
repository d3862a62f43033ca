"""The platoon program as picc.lower builds it from examples/platoon/platoon.pi,
for running the runtime's tests on the lowering pass's output too."""

from __future__ import annotations

import functools
from pathlib import Path

from picc.runtime.ir import ProgramTable

SPEC = Path(__file__).resolve().parents[2] / "examples" / "platoon" / "platoon.pi"


@functools.cache
def lowered_platoon() -> ProgramTable:
    from picc.driver import check_file
    from picc.lower import lower

    checked = check_file(str(SPEC))
    assert checked.ok and checked.program is not None, [str(d) for d in checked.diags]
    table = lower(checked.program, checked.diags)
    assert table is not None, [str(d) for d in checked.diags]
    return table
