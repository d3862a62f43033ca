"""Running one vehicle's hybrid automaton, one step per control period
(step 3 of ``docs/semantics.md``'s schedule).

The runner holds the current automaton and mode, the leader variables and the
parameters; :meth:`AutomatonRunner.step` takes the signals the behavior sent
this period and fires at most one transition: the first, in (priority, source
order), whose trigger signal (if any) is among the inputs and whose guard (if
any) holds.  Lower ``priority`` numbers go first; transitions of equal
priority keep their order in the table.
"""

from __future__ import annotations

from collections.abc import Mapping

from picc.runtime.io import NO_LAW, LawCall, ModeChange
from picc.runtime.ir import AutomatonTable, LawRef, ModeTable, Observations, TransitionTable
from picc.runtime.values import Vid

LEADER_REGISTER = "ldr"     # a reset source naming the leader register


class _ModeInfo:
    """A mode with its transitions sorted, the signals it reacts to, and whether
    any transition can fire without one (``unsignalled``: a guard alone)."""

    __slots__ = ("handled", "table", "transitions", "unsignalled")

    def __init__(self, table: ModeTable) -> None:
        self.table = table
        order = sorted(range(len(table.transitions)),
                       key=lambda i: (table.transitions[i].priority, i))
        self.transitions: tuple[TransitionTable, ...] = tuple(table.transitions[i] for i in order)
        self.handled = frozenset(t.signal for t in table.transitions if t.signal is not None)
        self.unsignalled = any(t.signal is None for t in table.transitions)


# a mode's _ModeInfo, shared by every runner of its automaton (it never
# changes): by the mode table's identity, the table kept with it
_INFO: dict[int, tuple[ModeTable, _ModeInfo]] = {}
_MAX_MODES = 4096


def _info_of(table: ModeTable) -> _ModeInfo:
    got = _INFO.get(id(table))
    if got is not None and got[0] is table:
        return got[1]
    info = _ModeInfo(table)
    if len(_INFO) >= _MAX_MODES:
        _INFO.clear()
    _INFO[id(table)] = (table, info)
    return info


class AutomatonRunner:
    """The automaton part of a vehicle's state."""

    __slots__ = (
        "_laws",
        "automata",
        "leader_vars",
        "mode",
        "params",
        "table",
        "user_params",
    )

    def __init__(self, automata: Mapping[str, AutomatonTable],
                 user_params: Mapping[str, float] | None) -> None:
        self.automata = automata
        self.user_params = dict(user_params or {})
        self.table: AutomatonTable | None = None
        self.mode: _ModeInfo | None = None
        self.params: dict[str, float] = dict(self.user_params)
        self.leader_vars: dict[str, Vid | None] = {}
        self._laws: tuple[LawCall, LawCall] | None = (NO_LAW, NO_LAW)

    # ------------------------------------------------------------ queries
    @property
    def name(self) -> str:
        return self.table.name if self.table is not None else ""

    @property
    def mode_name(self) -> str:
        return self.mode.table.name if self.mode is not None else ""

    def laws(self) -> tuple[LawCall, LawCall]:
        """The (longitudinal, lateral) law calls of the current mode."""
        laws = self._laws
        if laws is None:
            assert self.mode is not None
            m = self.mode.table
            laws = self._laws = (self._law(m.longitudinal), self._law(m.lateral))
        return laws

    def _law(self, ref: LawRef) -> LawCall:
        args = tuple(self.leader_vars.get(a) for a in ref.args)
        return LawCall(ref.law, args[0] if args else None, args)

    # ------------------------------------------------------------ changes
    def _mode_info(self, table: AutomatonTable, mode: str) -> _ModeInfo:
        return _info_of(table.modes[mode])

    def start(self, automaton: str | None, leader: Vid | None) -> None:
        """Enter ``automaton``'s initial mode applying its initial resets;
        leader variables of the same name are carried over."""
        if automaton is None:
            self.table, self.mode, self._laws = None, None, (NO_LAW, NO_LAW)
            return
        table = self.automata[automaton]
        old = self.leader_vars
        new: dict[str, Vid | None] = {v: old.get(v) for v in table.variables}
        for var, src in table.initial_resets:
            new[var] = leader if src == LEADER_REGISTER else old.get(src)
        self.table = table
        self.mode = self._mode_info(table, table.initial)
        self.leader_vars = new
        self.params = {name: p.default for name, p in table.params.items()}
        self.params.update(self.user_params)
        self._laws = None

    def step(self, inputs: list[str], obs: Observations, leader: Vid | None,
             now: float, signals_only: bool = False
             ) -> tuple[TransitionTable | None, ModeChange | None, int, int]:
        """Fire at most one transition (with ``signals_only``, one that takes
        a signal: a guard alone is left for the period's end).  Returns the
        transition, the mode change, and the numbers of dropped and ignored
        input signals."""
        info = self.mode
        if info is None:
            return None, None, len(inputs), 0
        fired: TransitionTable | None = None
        if info.transitions:
            params, lv = self.params, self.leader_vars
            for tr in info.transitions:
                sig = tr.signal
                if sig is None:
                    if signals_only:
                        continue
                elif sig not in inputs:
                    continue
                guard = tr.guard
                if guard is not None and not guard(obs, params, lv):
                    continue
                fired = tr
                break
        dropped = ignored = 0
        if inputs:
            handled = info.handled
            for s in inputs:
                if s not in handled:
                    dropped += 1
                elif fired is None or fired.signal != s:
                    ignored += 1
        if fired is None:
            return None, None, dropped, ignored
        assert self.table is not None
        from_aut, from_mode = self.table.name, info.table.name
        if fired.resets:
            old = self.leader_vars
            new = dict(old)
            for var, src in fired.resets:
                new[var] = leader if src == LEADER_REGISTER else old.get(src)
            self.leader_vars = new
        if fired.become:
            self.start(fired.target, leader)
            reason = "become"
        else:
            self.mode = self._mode_info(self.table, fired.target)
            reason = "transition"
        self._laws = None
        change = ModeChange(now, from_aut, from_mode, self.name, self.mode_name, fired.line,
                            fired.signal, fired.emits, reason)
        return fired, change, dropped, ignored
