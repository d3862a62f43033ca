"""What a vehicle's control period takes in and hands out, besides π
messages: observations, the low-level layer, and :class:`StepOutput`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Protocol

from picc.runtime.trace import Event
from picc.runtime.values import Value, Vid

if TYPE_CHECKING:
    from picc.runtime.engine import Vehicle


@dataclass(frozen=True, slots=True)
class LawCall:
    """The law driving one axis this period: ``f_x`` towards ``target``.

    ``args`` are the leader variables' values (``Vid`` or ``None`` when unset);
    ``target`` is the first of them, or ``None`` for a law without arguments.
    """

    law: str
    target: Vid | None
    args: tuple[Vid | None, ...] = ()


NO_LAW = LawCall("", None, ())      # a vehicle whose role has no automaton


@dataclass(frozen=True, slots=True)
class ServiceRequest:
    """``'join_ok<z, id>``: the low-level layer answers later with
    ``vehicle.answer(token, values)``."""

    token: int
    name: str
    args: tuple[Value, ...]


@dataclass(frozen=True, slots=True)
class ModeChange:
    """A change of automaton mode in one period.

    ``reason`` is ``"transition"`` (within an automaton), ``"become"`` (a
    transition into another automaton) or ``"role"`` (the behavior changed role
    and the automaton restarted in the one bound to it).
    """

    time: float
    from_automaton: str
    from_mode: str
    to_automaton: str
    to_mode: str
    line: int
    signal: str | None
    emits: tuple[str, ...]
    reason: str


@dataclass(frozen=True)
class StepOutput:
    """Everything a vehicle hands out in one control period (no ``__slots__``,
    so that :func:`make_output` can fill it fast)."""

    time: float
    role: str
    automaton: str
    mode: str
    longitudinal: LawCall
    lateral: LawCall
    commands: tuple[tuple[str, tuple[Value, ...]], ...]
    requests: tuple[ServiceRequest, ...]
    signals_to_automaton: tuple[str, ...]
    signals_from_automaton: tuple[str, ...]
    transitions: tuple[ModeChange, ...]
    events: tuple[Event, ...]


_new = object.__new__


def make_output(time: float, role: str, automaton: str, mode: str, longitudinal: LawCall,
                lateral: LawCall, commands: tuple[tuple[str, tuple[Value, ...]], ...],
                requests: tuple[ServiceRequest, ...], signals_to_automaton: tuple[str, ...],
                signals_from_automaton: tuple[str, ...], transitions: tuple[ModeChange, ...],
                events: tuple[Event, ...]) -> StepOutput:
    """``StepOutput(...)`` about three times faster: the instance's dict is
    filled at once (a frozen dataclass's ``__init__`` goes through
    ``object.__setattr__`` field by field).  The result is an ordinary, frozen
    ``StepOutput``."""
    o = _new(StepOutput)
    o.__dict__.update(
        time=time, role=role, automaton=automaton, mode=mode, longitudinal=longitudinal,
        lateral=lateral, commands=commands, requests=requests,
        signals_to_automaton=signals_to_automaton,
        signals_from_automaton=signals_from_automaton, transitions=transitions, events=events)
    return o


class LowLevel(Protocol):
    """The vehicle's own low-level layer, for queries other than the built-in
    ``get_id`` and ``get_ldr``."""

    def query(self, name: str, vehicle: Vehicle) -> tuple[Value, ...]:
        """The answer to query ``name`` (one value per bound name)."""
        ...


class StaticObservations:
    """Observations from a dict, for tests and scripted runs.

    ``observe("dist_x", Vid(2))`` looks up the key ``("dist_x", Vid(2))``, then
    ``"dist_x"``; a missing key gives ``default`` if one was given, else a
    ``KeyError`` naming the observable.  :meth:`set` changes a value on cue.
    """

    __slots__ = ("default", "values")

    def __init__(self, values: Mapping[object, float] | None = None, *,
                 default: float | None = None) -> None:
        self.values: dict[object, float] = dict(values or {})
        self.default = default

    def observe(self, name: str, *args: object) -> float:
        values = self.values
        if args:
            key = (name, *args)
            if key in values:
                return values[key]
        if name in values:
            return values[name]
        if self.default is not None:
            return self.default
        raise KeyError(f"no observation {name}{args if args else ''}")

    def set(self, name: str, *args: object, value: float) -> None:
        """Make ``observe(name, *args)`` answer ``value`` from now on."""
        self.values[(name, *args) if args else name] = value


@dataclass(slots=True)
class Stats:
    """Counters of one vehicle since it was made."""

    periods: int = 0
    sends: int = 0               # point-to-point outputs completed or offered
    local_syncs: int = 0         # of which synchronised inside the vehicle
    offers: int = 0              # offers handed to the transport
    receives: int = 0            # point-to-point inputs
    broadcasts: int = 0          # broadcasts sent
    broadcasts_received: int = 0  # receipts by a ready thread (one per thread)
    broadcasts_lost: int = 0     # broadcasts that arrived with no thread ready
    commands: int = 0
    queries: int = 0
    requests: int = 0            # service requests
    answers: int = 0             # service answers delivered to a thread
    signals_out: int = 0         # signals handed to the automaton
    signals_in: int = 0          # automaton signals taken by a thread
    dropped_signals: int = 0     # sent in a mode with no transition for them
    ignored_signals: int = 0     # had a transition in the mode, but it did not fire
    transitions: int = 0
    role_changes: int = 0
    threads_spawned: int = 0
    undeliverable: int = 0       # offers/takens the transport gave up on
    misrouted: int = 0           # messages for another address, or stale Taken
    arity_mismatches: int = 0    # messages with a different number of values than binds
    rejected: int = 0            # received values that did not fit their use: dropped
    bad_values: int = 0          # a value reached a use it does not fit: the thread ended
    own_frames: int = 0          # messages claiming this vehicle's own address: dropped
    timeouts: int = 0            # after(t) fired (a timeout branch, a delay, a replication)
    withdrawals: int = 0         # offers of an output branch withdrawn (another branch won)
    late_taken: int = 0          # Taken for an offer already withdrawn (taken as we gave up)
    offers_withdrawn: int = 0    # offers to this vehicle withdrawn before a thread took them
    offers_overflow: int = 0     # offers dropped: MAX_PENDING_OFFERS already waited unread
    late_withdrawals: int = 0    # withdrawals of offers a thread had already taken
    last_bad_value: str = ""     # where the last bad value was met, for the report

    def as_dict(self) -> dict[str, int | str]:
        return {f.name: getattr(self, f.name) for f in fields(self)}
