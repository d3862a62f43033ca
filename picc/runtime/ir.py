"""The state tables a compiled spec is made of: the contract between the
compiler (``picc.lower`` builds them, ``picc.codegen`` prints them into the
generated modules), the runtime (``picc.runtime.engine`` runs them) and the
verifier (``picc.verify`` explores them).

A **behavior** is a :class:`BehaviorTable`: its definitions, each with a frame
layout, and a flat tuple of :class:`State` values indexed by int.  A thread is
``(behavior, state index, frame)`` where the frame is a list of values; an
operand is either a frame slot (``int``) or a literal (:class:`Lit`).

An **automaton** is an :class:`AutomatonTable` of modes, flows and transitions;
guards are Python functions the code generator writes (reading observations
and parameters only).

Every state and mode carries the spec line it comes from.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol


@dataclass(frozen=True, slots=True)
class Lit:
    """A literal operand: ``True`` or ``False``."""

    value: bool


Operand = int | Lit          # a frame slot, or a literal


# --------------------------------------------------------------- π operations
# Every operation names its successor state(s) by index in the behavior's
# ``states`` tuple.

@dataclass(frozen=True, slots=True)
class Send:
    """``'c<args>``: synchronous point-to-point output on the name in slot ``chan``."""

    chan: int
    args: tuple[Operand, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Recv:
    """``c(binds)``: input on the name in slot ``chan``, storing values in ``binds``."""

    chan: int
    binds: tuple[int, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Bcast:
    """``'b<args>``: asynchronous broadcast to the vehicles in radio range."""

    args: tuple[Operand, ...]
    next: int


@dataclass(frozen=True, slots=True)
class BRecv:
    """``r(binds)``: receive a broadcast."""

    binds: tuple[int, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Command:
    """``'drive``, ``'set_ldr<v>``: an interface command, taken at once."""

    name: str
    args: tuple[Operand, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Query:
    """``get_id(id)``: an interface query, answered at once into ``binds``."""

    name: str
    binds: tuple[int, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Service:
    """``'join_ok<z, id>``: request a service; the answer arrives later on ``reply``."""

    name: str
    reply: int
    args: tuple[Operand, ...]
    next: int


@dataclass(frozen=True, slots=True)
class SigOut:
    """``'align_start``: a signal to the behavior's automaton (an automaton input)."""

    name: str
    next: int


@dataclass(frozen=True, slots=True)
class SigIn:
    """``align_done``: wait for a signal the automaton emitted (an automaton output)."""

    name: str
    next: int


@dataclass(frozen=True, slots=True)
class Tau:
    """``tau``: a silent step."""

    next: int


@dataclass(frozen=True, slots=True)
class After:
    """``after(t)``: ``seconds`` of control time.

    As a state of its own it is a delay: the thread waits until ``seconds``
    have passed since it reached the state, then goes to ``next``.  As a branch
    of a :class:`Select` it is a timeout: taken when ``seconds`` have passed
    since the choice became current and no other branch was taken first.
    """

    seconds: float
    next: int


@dataclass(frozen=True, slots=True)
class Fresh:
    """``(new x, y)``: store fresh names in the slots."""

    slots: tuple[int, ...]
    next: int


@dataclass(frozen=True, slots=True)
class Fork:
    """``P || Q``: a thread per branch, each with a copy of the frame; this thread ends."""

    branches: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Replicate:
    """``!π.P``: wait at input state ``guard``; each receipt spawns a copy at the
    guard's successor while this thread keeps waiting.

    When the replicated process is a call (``!Listen(x)``), ``target`` names the
    definition and ``args`` fill its parameters in a new frame; ``guard`` is then
    a state of that definition.  Otherwise ``target`` is None and the frame is
    this thread's own.
    """

    guard: int
    target: tuple[str, str] | None = None
    args: tuple[Operand, ...] = ()


@dataclass(frozen=True, slots=True)
class Match:
    """``x:[v => P, ...]``: go to the first arm whose operand equals the subject;
    else ``default``; else the thread ends."""

    subject: Operand
    arms: tuple[tuple[Operand, int], ...]
    default: int | None


@dataclass(frozen=True, slots=True)
class Select:
    """``P + Q``: each branch state starts with an input, ``tau``, a match or an
    :class:`After`; the first branch able to proceed (in order) commits, the
    others are dropped.  At most one branch may be a :class:`Send`, and only
    beside an :class:`After` branch: the output is offered while the choice is
    current and withdrawn when another branch commits first."""

    branches: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Call:
    """``A(u, v)``: continue in definition ``target = (behavior, name)`` with a new
    frame whose parameter slots hold ``args``.  A call into another behavior's
    entry point changes the vehicle's role.  Ends the thread's turn for this period."""

    target: tuple[str, str]
    args: tuple[Operand, ...]


@dataclass(frozen=True, slots=True)
class End:
    """``0``: the thread ends."""


Op = (Send | Recv | Bcast | BRecv | Command | Query | Service | SigOut | SigIn | Tau | After
      | Fresh | Fork | Replicate | Match | Select | Call | End)


@dataclass(frozen=True, slots=True)
class State:
    """One continuation point: ``name`` like ``Ident.2``, its spec line, its operation."""

    name: str
    line: int
    op: Op


@dataclass(frozen=True, slots=True)
class DefInfo:
    """A definition: its entry state, frame size and slot names (params first)."""

    name: str
    entry: int
    params: tuple[str, ...]
    slots: tuple[str, ...]
    line: int


@dataclass(frozen=True, slots=True)
class BehaviorTable:
    """A compiled behavior; ``entry`` is the definition carrying its name."""

    name: str
    definitions: Mapping[str, DefInfo]
    states: tuple[State, ...]
    signals_out: tuple[str, ...]      # automaton inputs this behavior sends
    signals_in: tuple[str, ...]       # automaton outputs this behavior waits for
    path: str = ""

    @property
    def entry(self) -> DefInfo:
        return self.definitions[self.name]


# ------------------------------------------------------------------ automata

class Observations(Protocol):
    """What a guard may read: the vehicle's view of the world this period."""

    def observe(self, name: str, *args: object) -> float:
        """The value of observable ``name`` (``dist_x``, ``speed``...) for the arguments."""
        ...


Guard = Callable[[Observations, Mapping[str, float], Mapping[str, object]], bool]


@dataclass(frozen=True, slots=True)
class LawRef:
    """The law driving one axis: ``f_x(L)`` is ``LawRef("f_x", ("L",))``."""

    law: str
    args: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class TransitionTable:
    """A transition: trigger signal and/or guard, resets, emitted signals, target.

    ``become`` marks a target that is another automaton (a change of role).
    ``guard_text`` is the guard as written, for traces and graphs.
    """

    line: int
    signal: str | None
    guard: Guard | None
    guard_text: str
    resets: tuple[tuple[str, str], ...]     # (leader variable, source) in order
    emits: tuple[str, ...]
    target: str
    become: bool
    priority: int


@dataclass(frozen=True, slots=True)
class ModeTable:
    """A mode: the law on each axis and the transitions, in priority order."""

    name: str
    line: int
    longitudinal: LawRef
    lateral: LawRef
    transitions: tuple[TransitionTable, ...]


@dataclass(frozen=True, slots=True)
class ParamInfo:
    """A parameter's default and unit (``""`` for none)."""

    default: float
    unit: str


@dataclass(frozen=True, slots=True)
class AutomatonTable:
    """A compiled hybrid automaton."""

    name: str
    params: Mapping[str, ParamInfo]
    variables: tuple[str, ...]
    initial: str
    initial_resets: tuple[tuple[str, str], ...]
    modes: Mapping[str, ModeTable]
    inputs: tuple[str, ...]      # signals it reacts to
    outputs: tuple[str, ...]     # signals it emits
    line: int = 0
    path: str = ""               # the file it is declared in (its lines are that file's)


@dataclass(frozen=True, slots=True)
class ProgramTable:
    """A whole compiled spec: behaviors, automata, roles (behavior -> automaton),
    the interface kinds of its free names, and the spec's hash.

    ``types`` gives the declared types (``vehicle``, ``bool``, ``name``) of the
    objects of each command and service (after a service's reply channel) and
    of the results of each query: what :mod:`picc.runtime.kinds` checks received
    values against."""

    behaviors: Mapping[str, BehaviorTable]
    automata: Mapping[str, AutomatonTable]
    roles: Mapping[str, str]
    interface: Mapping[str, str]          # name -> command | query | service | signal
    spec_path: str
    spec_hash: str
    types: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
