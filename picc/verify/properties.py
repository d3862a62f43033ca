"""The properties the verifier checks, and the notation for a spec's own.

Built in (checked by default, reported one by one):

``no_deadlock``
    No reachable *terminal* state (no step possible but stuttering of inert
    threads) has a thread that is blocked and not idle.  Idle threads are
    replicated listeners (``!r(x) . P``, ``!Listen(x)``), server loops waiting
    for their next request (``Lock(l) = l . l . Lock(l)`` at ``Lock``) and inert threads —
    threads that can only emit stateless commands forever (``Leader =
    'drive . Leader``); a state where only those remain is the intended
    endless behaviour, not a deadlock.
``joiners_become_followers``
    ``eventually all Joiner become Follower``: from every reachable state a
    state where every vehicle that started as a Joiner has role Follower is
    reachable (AG EF).  Under strong fairness — a choice the system faces
    infinitely often is resolved every way infinitely often — and in a finite
    state space this is equivalent to: every fair run reaches such a state.
``exclusive_cooperation``
    No vehicle ever has two threads in *committed* states: states reached
    past a match arm on ``True`` (the Follower's ``Respond(y, flag)``
    committing to a joiner, the Joiner's ``Ans`` committing to a follower).
    For the platoon protocol: no follower runs ``Send_Ldr``/``Rcv_Ldr``/
    ``Align``/``Wait`` for two joiners at once.
``no_stuck_thread`` (for specs with timeouts, and with ``--faults``)
    No thread of a live vehicle waits for ever: every thread completes, is
    idle (as for no_deadlock) or is released by a timeout.  Fails in a
    terminal state with a blocked thread that is not idle on a vehicle that
    has not crashed (a crashed vehicle has no threads), and in any state
    holding a thread whose point-to-point offer was lost for good (``--faults
    loss``) and that has no timeout to go on by.
``no_orphan_message``
    No message is sent that no process will ever receive: no signal is sent
    to an automaton in a mode with no transition for it (it would be
    dropped), no point-to-point output on something that is not a channel,
    and no terminal state holds a blocked output or an unanswerable service
    request.

User properties live in a sidecar file (``SPEC.props`` next to ``SPEC.pi``,
or ``--props FILE``), one per line::

    property one_leader:   always count(role == Leader) <= 1
    property all_join:     eventually all Joiner become Follower
    property no_lost_ldr:  never count(role == Follower and ldr == none) > 0

``always P`` is an invariant, ``never P`` is ``always not P``, ``eventually P``
is AG EF P as above.  ``P`` combines comparisons of integer terms
(``count(pred)``, numbers) with ``and``, ``or``, ``not`` and parentheses, and
``all R become S`` (every vehicle that started as R now has role S).  A
``pred`` speaks of one vehicle: ``role``, ``initial`` (its role at the
start), ``mode`` (its automaton's mode), ``automaton`` compared with ``==``
/ ``!=`` to a name, and ``ldr == none`` / ``ldr != none``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from picc.diagnostics import split_lines
from picc.runtime.ir import After, Replicate, Send
from picc.verify.model import Model
from picc.verify.state import AUTO, LDR, MODE, ROLE, SERV, THREADS, GState
from picc.verify.step import LOST

Pred = Callable[[GState], bool]


@dataclass(frozen=True)
class Property:
    """A named property: ``kind`` is deadlock, orphan, invariant or eventually."""

    name: str
    kind: str
    text: str
    pred: Pred | None = None
    line: int = 0
    # for an invariant that holds of a state when it holds of each vehicle:
    # that test of one vehicle (the explorer remembers it per vehicle)
    vpred: Callable[[Any], bool] | None = None


class PropertyError(ValueError):
    """A property line is malformed: ``path:line:col: message``."""


# ------------------------------------------------------------ built-ins

def idle(model: Model, beh: str, st: int) -> bool:
    info = model.info[beh]
    return (info.inert[st] or info.server[st] or info.awaits_never[st]
            or isinstance(model.behaviors[beh].states[st].op, Replicate))


def blocked_threads(model: Model, state: GState) -> list[tuple[int, tuple[Any, ...]]]:
    """In a terminal state: the threads that are not idle, with their vehicle address."""
    return [(a + 1, t) for a, veh in enumerate(state) for t in veh[THREADS]
            if not idle(model, t[0], t[1])]


def orphans_in(model: Model, state: GState) -> list[str]:
    """In a terminal state: outputs and service requests nobody will ever take."""
    out = []
    for a, veh in enumerate(state):
        for t in veh[THREADS]:
            if isinstance(model.behaviors[t[0]].states[t[1]].op, Send):
                out.append(f"vehicle {a + 1}: output at {model.behaviors[t[0]].states[t[1]].name}")
        for name, _, _ in veh[SERV]:
            out.append(f"vehicle {a + 1}: `{name}` request whose answer nobody takes")
    return out


def lost_threads(state: GState) -> list[tuple[int, tuple[Any, ...]]]:
    """Threads whose offer was lost for good (``--faults loss``): they wait for ever."""
    return [(a + 1, t) for a, veh in enumerate(state) for t in veh[THREADS]
            if t[2] and t[2][-1] is LOST]


def stuck_free(state: GState) -> bool:
    return not lost_threads(state)


def _no_lost_thread(veh: tuple[Any, ...]) -> bool:
    return not any(t[2] and t[2][-1] is LOST for t in veh[THREADS])


def committed_count(model: Model, veh: tuple[Any, ...]) -> int:
    info = model.info
    n = 0
    threads: tuple[Any, ...] = veh[THREADS]
    t: tuple[str, int, tuple[Any, ...]]             # (its fields unboxed)
    for t in threads:
        beh: str = t[0]
        st: int = t[1]
        n += info[beh].committed[st]
    return n


def builtin_properties(model: Model, initial_roles: tuple[str, ...],
                       faults: frozenset[str] = frozenset()) -> list[Property]:
    timed = any(isinstance(st.op, After) for bt in model.behaviors.values() for st in bt.states)
    props = [Property("no_deadlock", "deadlock", "no thread waits forever with no possible partner")]
    if "Joiner" in initial_roles and "Follower" in model.behaviors:
        joiners = [i for i, r in enumerate(initial_roles) if r == "Joiner"]
        props.append(Property(
            "joiners_become_followers", "eventually", "eventually all Joiner become Follower",
            lambda s: all(s[i][ROLE] == "Follower" for i in joiners)))
    props.append(Property(
        "exclusive_cooperation", "invariant",
        "no vehicle is committed (past a True arm) to two partners at once",
        lambda s: all(committed_count(model, v) <= 1 for v in s),
        vpred=lambda v: committed_count(model, v) <= 1))
    props.append(Property("no_orphan_message", "orphan",
                          "no message is sent that no process will ever receive"))
    if faults or timed:
        props.append(Property(
            "no_stuck_thread", "stuck",
            "no thread of a live vehicle waits for ever: each completes or a timeout releases it",
            stuck_free, vpred=_no_lost_thread))
    return props


# ------------------------------------------------------------ notation

def _or(a: Pred, b: Pred) -> Pred:
    return lambda s: a(s) or b(s)


def _and(a: Pred, b: Pred) -> Pred:
    return lambda s: a(s) and b(s)


def _not(a: Pred) -> Pred:
    return lambda s: not a(s)


VPred = Callable[[int, Any], bool]


def _vor(a: VPred, b: VPred) -> VPred:
    return lambda i, v: a(i, v) or b(i, v)


def _vand(a: VPred, b: VPred) -> VPred:
    return lambda i, v: a(i, v) and b(i, v)


_TOKEN = re.compile(r"\s*(<=|>=|==|!=|<|>|\(|\)|[A-Za-z_][A-Za-z0-9_']*|[0-9]+)")


class _Parser:
    def __init__(self, text: str, where: str, col0: int, initial_roles: tuple[str, ...]) -> None:
        self.toks: list[tuple[str, int]] = []
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if m is None:
                raise PropertyError(f"{where}:{col0 + pos + 1}: unexpected `{text[pos:].strip()[:10]}`")
            self.toks.append((m.group(1), col0 + m.start(1) + 1))
            pos = m.end()
        self.i = 0
        self.where = where
        self.roles = initial_roles

    def peek(self) -> str:
        return self.toks[self.i][0] if self.i < len(self.toks) else ""

    def take(self, want: str | None = None) -> str:
        if self.i >= len(self.toks):
            raise PropertyError(f"{self.where}: the property ends early"
                                + (f"; expected `{want}`" if want else ""))
        tok, col = self.toks[self.i]
        if want is not None and tok != want:
            raise PropertyError(f"{self.where}:{col}: expected `{want}`, found `{tok}`")
        self.i += 1
        return tok

    def error(self, msg: str) -> PropertyError:
        col = self.toks[self.i][1] if self.i < len(self.toks) else 0
        return PropertyError(f"{self.where}:{col}: {msg}")

    # state-level formula
    def formula(self) -> Pred:
        left = self.conj()
        while self.peek() == "or":
            self.take()
            right = self.conj()
            left = _or(left, right)
        return left

    def conj(self) -> Pred:
        left = self.neg()
        while self.peek() == "and":
            self.take()
            right = self.neg()
            left = _and(left, right)
        return left

    def neg(self) -> Pred:
        if self.peek() == "not":
            self.take()
            inner = self.neg()
            return lambda s: not inner(s)
        if self.peek() == "all":
            self.take()
            src = self.take()
            self.take("become")
            dst = self.take()
            idx = [i for i, r in enumerate(self.roles) if r == src]
            return lambda s: all(s[i][ROLE] == dst for i in idx)
        if self.peek() == "(":
            save = self.i
            self.take()
            try:
                inner = self.formula()
                self.take(")")
                if self.peek() not in ("<", ">", "<=", ">=", "==", "!="):
                    return inner
            except PropertyError:
                pass
            self.i = save
        return self.comparison()

    def term(self) -> Callable[[GState], int]:
        tok = self.peek()
        if tok.isdigit():
            self.take()
            n = int(tok)
            return lambda s: n
        if tok == "count":
            self.take()
            self.take("(")
            pred = self.vformula()
            self.take(")")
            return lambda s: sum(1 for i, v in enumerate(s) if pred(i, v))
        raise self.error(f"expected a number or `count(...)`, found `{tok or 'the end'}`")

    def comparison(self) -> Pred:
        left = self.term()
        op = self.take()
        ops: dict[str, Callable[[int, int], bool]] = {
            "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
            ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b}
        if op not in ops:
            self.i -= 1
            raise self.error(f"expected a comparison (<, <=, ==, !=, >=, >), found `{op}`")
        right = self.term()
        f = ops[op]
        return lambda s: f(left(s), right(s))

    # vehicle-level formula (inside count)
    def vformula(self) -> Callable[[int, Any], bool]:
        left = self.vconj()
        while self.peek() == "or":
            self.take()
            right = self.vconj()
            left = _vor(left, right)
        return left

    def vconj(self) -> Callable[[int, Any], bool]:
        left = self.vatom()
        while self.peek() == "and":
            self.take()
            right = self.vatom()
            left = _vand(left, right)
        return left

    def vatom(self) -> Callable[[int, Any], bool]:
        tok = self.peek()
        if tok == "not":
            self.take()
            inner = self.vatom()
            return lambda i, v: not inner(i, v)
        if tok == "(":
            self.take()
            inner = self.vformula()
            self.take(")")
            return inner
        fields = {"role": ROLE, "mode": MODE, "automaton": AUTO}
        if tok in fields or tok in ("initial", "ldr"):
            self.take()
            op = self.take()
            if op not in ("==", "!="):
                self.i -= 1
                raise self.error(f"`{tok}` is compared with == or !=")
            name = self.take()
            eq = op == "=="
            if tok == "ldr":
                if name != "none":
                    self.i -= 1
                    raise self.error("`ldr` is compared with `none`")
                return lambda i, v: (v[LDR] is None) == eq
            if tok == "initial":
                roles = self.roles
                return lambda i, v: (roles[i] == name) == eq
            k = fields[tok]
            return lambda i, v: (v[k] == name) == eq
        raise self.error(f"expected role, initial, mode, automaton or ldr, found `{tok or 'the end'}`")


_LINE = re.compile(r"^\s*property\s+([a-z_][a-z0-9_]*)\s*:\s*(always|never|eventually)\s+(.*)$")


def parse_properties(text: str, path: str, initial_roles: tuple[str, ...]) -> list[Property]:
    """The properties of a sidecar file (see the module doc)."""
    out: list[Property] = []
    for n, raw in enumerate(split_lines(text), 1):
        line = raw.split("#", 1)[0]
        if not line.strip():
            continue
        m = _LINE.match(line)
        if m is None:
            raise PropertyError(f"{path}:{n}:1: expected `property NAME: always|never|eventually ...`")
        name, kind, body = m.group(1), m.group(2), m.group(3)
        p = _Parser(body, f"{path}:{n}", m.start(3), initial_roles)
        pred = p.formula()
        if p.i != len(p.toks):
            raise p.error(f"unexpected `{p.peek()}` after the property")
        if kind == "never":
            pred = _not(pred)
        out.append(Property(name, "eventually" if kind == "eventually" else "invariant",
                            f"{kind} {body.strip()}", pred, n))
    return out
