"""The AST of a .pi spec: small frozen dataclasses, each with its source span.

Process part (``docs/language.md``) first, then interfaces, automata
and roles.  Nothing here refers to lark; the parser converts.
"""

from __future__ import annotations

from dataclasses import dataclass

from picc.diagnostics import Span

# ----------------------------------------------------------------- values


@dataclass(frozen=True, slots=True)
class Ident:
    """An occurrence of an identifier: a name (lower case) or a process (upper case)."""

    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Const:
    """A boolean constant, ``True``/``T`` or ``False``/``F``."""

    value: bool
    span: Span


Value = Ident | Const

# --------------------------------------------------------------- prefixes


@dataclass(frozen=True, slots=True)
class Output:
    """``'x<v, ...>``: send on x (on ``b``, a broadcast); ``'x`` sends no object."""

    channel: Ident
    objects: tuple[Value, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Input:
    """``x(y, ...)``: receive on x (on ``r``, a broadcast), binding the names."""

    channel: Ident
    binders: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Tau:
    """``tau``: a silent step."""

    span: Span


@dataclass(frozen=True, slots=True)
class After:
    """``after(t)``: a timeout branch of a choice, or a delay before what follows.

    ``seconds`` is the value written (None when the argument is a name);
    ``text`` is the argument as written, for diagnostics and ``picc fmt``.
    """

    seconds: float | None
    text: str
    span: Span


Prefix = Output | Input | Tau | After

# -------------------------------------------------------------- processes


@dataclass(frozen=True, slots=True)
class Nil:
    """``0``: inaction (also the implicit end of ``π`` with no ``. P``)."""

    span: Span
    implicit: bool = False


@dataclass(frozen=True, slots=True)
class Seq:
    """``π . P``: a prefix then a process."""

    prefix: Prefix
    body: Process
    span: Span


@dataclass(frozen=True, slots=True)
class Par:
    """``P || Q || ...``: parallel composition (two or more parts)."""

    parts: tuple[Process, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Choice:
    """``P + Q + ...``: choice (two or more branches)."""

    branches: tuple[Process, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Repl:
    """``!P``: replication."""

    body: Process
    span: Span


@dataclass(frozen=True, slots=True)
class Restrict:
    """``(new x, y) P``: fresh private names scoped over P."""

    names: tuple[Ident, ...]
    body: Process
    span: Span


@dataclass(frozen=True, slots=True)
class Arm:
    """``v => P`` in a match; ``pattern`` is None for the default arm ``_``."""

    pattern: Value | None
    body: Process
    span: Span


@dataclass(frozen=True, slots=True)
class Match:
    """``x:[v => P, ...]``: continue with the first arm whose value equals x."""

    subject: Ident
    arms: tuple[Arm, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Call:
    """``A(u, v)`` or ``A``: instantiate a definition or another behavior."""

    name: Ident
    args: tuple[Value, ...]
    span: Span
    has_parens: bool = False


Process = Nil | Seq | Par | Choice | Repl | Restrict | Match | Call

# ------------------------------------------------------------- behaviors


@dataclass(frozen=True, slots=True)
class Definition:
    """``A(x, y) = P``: a parametric process definition."""

    name: Ident
    params: tuple[Ident, ...]
    body: Process
    span: Span
    has_parens: bool = False


@dataclass(frozen=True, slots=True)
class Behavior:
    """``behavior Name { ... }``: definitions; the one named Name is the entry point."""

    name: Ident
    definitions: tuple[Definition, ...]
    span: Span


# ------------------------------------------------------------- interfaces


@dataclass(frozen=True, slots=True)
class Member:
    """One member of an interface: a π name of some kind, a law or an observable.

    ``kind`` is one of command, query, service, signal, law, observable.
    ``params`` are the value types it carries (vehicle, bool, name); a service's
    ``results`` are the types answered on its reply channel; a law's ``axis``
    is longitudinal or lateral; an observable's ``unit`` is its physical unit.
    """

    kind: str
    name: Ident
    params: tuple[str, ...]
    span: Span
    results: tuple[str, ...] = ()
    axis: str = ""
    unit: str = ""


@dataclass(frozen=True, slots=True)
class Interface:
    """``interface name extends other { members }``."""

    name: Ident
    extends: tuple[Ident, ...]
    members: tuple[Member, ...]
    span: Span


# --------------------------------------------------------------- automata


@dataclass(frozen=True, slots=True)
class Number:
    """A numeric literal in a guard or a parameter default."""

    value: float
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Name:
    """A parameter (or other scalar) named in a guard."""

    ident: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class ObsCall:
    """An observable applied to leader variables, ``dist_x(L)``."""

    name: Ident
    args: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Abs:
    """``|e|``: absolute value."""

    operand: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Neg:
    """``-e``."""

    operand: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class BinOp:
    """``a + b``, ``a - b``, ``a * b``."""

    op: str
    left: Expr
    right: Expr
    span: Span


Expr = Number | Name | ObsCall | Abs | Neg | BinOp


@dataclass(frozen=True, slots=True)
class Compare:
    """``e < e`` (also <=, >, >=, ==)."""

    op: str
    left: Expr
    right: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class BoolOp:
    """``g and g``, ``g or g`` (two or more operands)."""

    op: str
    operands: tuple[Guard, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Not:
    """``not g``."""

    operand: Guard
    span: Span


Guard = Compare | BoolOp | Not


@dataclass(frozen=True, slots=True)
class Param:
    """``param d_x: m = 8.0``: a numeric parameter with an optional unit."""

    name: Ident
    unit: str | None
    default: Number
    span: Span


@dataclass(frozen=True, slots=True)
class Reset:
    """``L' := L`` or ``L := ldr``: assign a leader variable."""

    target: Ident
    source: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class Emit:
    """An output signal of a transition, ``/ align_done``."""

    signal: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class Flow:
    """``x' = f_x(L)``: the law driving one axis in a mode, with its arguments."""

    variable: Ident
    law: Ident
    args: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Transition:
    """``on s when g / actions -> Target priority n``.

    ``become`` is true when the target names another automaton (``-> become
    FollowerHA``): the vehicle continues in that automaton's initial mode.
    """

    signal: Ident | None
    guard: Guard | None
    resets: tuple[Reset, ...]
    emits: tuple[Emit, ...]
    target: Ident
    become: bool
    priority: int | None
    span: Span


@dataclass(frozen=True, slots=True)
class Mode:
    """``mode Name { flows; transitions }``."""

    name: Ident
    flows: tuple[Flow, ...]
    transitions: tuple[Transition, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Initial:
    """``initial Mode / L := ldr``: the initial mode and assignment."""

    mode: Ident
    resets: tuple[Reset, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Automaton:
    """``automaton Name { params; var L, L'; initial ...; modes }``.

    ``more_initials`` keeps any further ``initial`` declarations (an error,
    E0227, reported by the automaton checks) so that parsing can go on.
    """

    name: Ident
    params: tuple[Param, ...]
    variables: tuple[Ident, ...]
    initial: Initial | None
    modes: tuple[Mode, ...]
    span: Span
    more_initials: tuple[Initial, ...] = ()


# ------------------------------------------------------------------ roles


@dataclass(frozen=True, slots=True)
class Role:
    """``role Behavior : Automaton``: bind a behavior to its hybrid automaton."""

    behavior: Ident
    automaton: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class Import:
    """``import "file.pi"``: declarations of another file, relative to this one."""

    path: str
    span: Span


Item = Behavior | Interface | Automaton | Role | Import


@dataclass(frozen=True, slots=True)
class Spec:
    """A whole .pi file."""

    path: str
    items: tuple[Item, ...]

    @property
    def behaviors(self) -> tuple[Behavior, ...]:
        return tuple(i for i in self.items if isinstance(i, Behavior))

    @property
    def interfaces(self) -> tuple[Interface, ...]:
        return tuple(i for i in self.items if isinstance(i, Interface))

    @property
    def automata(self) -> tuple[Automaton, ...]:
        return tuple(i for i in self.items if isinstance(i, Automaton))

    @property
    def roles(self) -> tuple[Role, ...]:
        return tuple(i for i in self.items if isinstance(i, Role))

    @property
    def imports(self) -> tuple[Import, ...]:
        return tuple(i for i in self.items if isinstance(i, Import))
