"""Helpers for the runtime's tests: small programs and a loop over vehicles."""

from __future__ import annotations

from collections.abc import Callable, Iterable

from picc.runtime import Event, StaticObservations, StepOutput, Vehicle
from picc.runtime.ir import AutomatonTable, BehaviorTable, LawRef, ModeTable, ProgramTable

from .asm import Asm

PERIOD = 0.1


def program(*behaviors: Asm | BehaviorTable, automata: Iterable[AutomatonTable] = (),
            roles: dict[str, str] | None = None) -> ProgramTable:
    tables = [b.build() if isinstance(b, Asm) else b for b in behaviors]
    return ProgramTable({t.name: t for t in tables}, {a.name: a for a in automata},
                        dict(roles or {}), {}, "test.pi", "test")


def one_mode(name: str, mode: str = "M", transitions=(), variables=(), initial_resets=(),
             modes=None, params=None) -> AutomatonTable:
    """An automaton; ``modes`` maps extra mode names to their transitions."""
    all_modes = {mode: transitions, **(modes or {})}
    return AutomatonTable(
        name, params or {}, tuple(variables), mode, tuple(initial_resets),
        {m: ModeTable(m, 1, LawRef("g_x", ()), LawRef("g_y", ()), tuple(trs))
         for m, trs in all_modes.items()},
        (), ())


def run(vehicles: list[Vehicle], periods: int, obs: StaticObservations | None = None, *,
        start: int = 1, answer: Callable[[Vehicle, object], tuple] | None = None,
        cue: Callable[[int, list[Vehicle]], None] | None = None,
        ) -> list[list[StepOutput]]:
    """Step every vehicle ``periods`` times (same ``now`` for all); returns the
    outputs per period.  ``answer(vehicle, request)`` answers service requests
    right after the period; ``cue(k, vehicles)`` runs before period k."""
    obs = obs or StaticObservations(default=0.0)
    outs = []
    for k in range(start, start + periods):
        if cue is not None:
            cue(k, vehicles)
        row = []
        for v in vehicles:
            out = v.step(k * PERIOD, obs)
            row.append(out)
            if answer is not None:
                for r in out.requests:
                    v.answer(r.token, answer(v, r))
        outs.append(row)
    return outs


def events(outs: list[list[StepOutput]], kinds: tuple[str, ...] | None = None) -> list[Event]:
    return [e for row in outs for o in row for e in o.events
            if kinds is None or e.kind in kinds]
