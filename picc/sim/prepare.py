"""From a scenario file to what :func:`picc.sim.loop.run` needs: the checked
scenario and the spec's generated controllers (compiled once, cached)."""

from __future__ import annotations

from picc.diagnostics import Diagnostics, SourceMap
from picc.sim.compiled import Controllers, load
from picc.sim.scenario import Scenario, load_scenario


def prepare(path: str, diags: Diagnostics,
            sources: SourceMap) -> tuple[Scenario, Controllers] | None:
    """Check the scenario, compile its spec; None if either has errors."""
    compiled: dict[str, Controllers | None] = {}

    def spec_info(spec_path: str) -> tuple[tuple[str, ...], dict[str, tuple[str, ...]],
                                           int] | None:
        ctl = load(spec_path, diags, sources)
        compiled[spec_path] = ctl
        if ctl is None:
            return None
        prog = ctl.program
        # a vehicle's parameters apply to every automaton it runs (a joiner
        # becomes a follower), so any automaton's parameter may be set
        names = tuple(sorted({p for a in prog.automata.values() for p in a.params}))
        params = {role: names for role in prog.behaviors}
        # the largest frame a CanEndpoint sends (what [can] security grows)
        largest = max((n for name, (_, n, _) in ctl.codec.MESSAGES.items()
                       if name.startswith("PI_")), default=0)
        return tuple(prog.behaviors), params, largest

    sc = load_scenario(path, diags, sources, spec_info)
    if sc is None or diags.has_errors:
        return None
    ctl = compiled.get(sc.spec_path)
    if ctl is None:
        return None
    return sc, ctl
