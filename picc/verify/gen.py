"""Small random well-formed specs and instances, for differential testing of
the verifier against SPIN (``tests/verify/test_differential.py``,
``bench/bench_differential.py``).

A spec has a ``Leader`` behavior and, in most, a ``Follower`` one; the
instance is one leader and zero to two followers.  Processes are drawn from
a grammar of the constructs the verifier and the Promela export share:
output and input with name passing (fresh names travel over channels),
``new``, replication guarded by an input or a broadcast input, choice
between inputs, broadcast inputs and ``tau``, match on received values,
broadcast ``'b<x>`` and ``r(x)``, an endless command loop
(``Loop = 'drive . 'keep_dist . Loop``, inert) beside a process, a lock server (``Lock(acq, rel) = acq .
rel . Lock(acq, rel)``) whose clients commit past a ``True`` arm between
taking and giving back the lock, commands and ``get_id``; timeouts: a delay ``after(t) . P``, a timeout
branch in a choice, an output that gives up (``'c<v> . P + after(t) . Q``)
and a timed replication ``!after(t) . P``; and the faults the spec is
verified under (none, ``loss``, ``crash`` or both).  Every name is bound
once (no shadowing); a
received name may be used as a channel or as a value whatever it holds (a
value that is no channel blocks an output on it in both tools alike).

The drawing goes through a :class:`Chooser`: :class:`RandomChooser` for the
bench (fast, seeded), and hypothesis's ``data.draw`` in the tests
(:func:`hypothesis_chooser`) so that failures shrink.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

T = TypeVar("T")


class Chooser(Protocol):
    def integer(self, lo: int, hi: int) -> int: ...
    def pick(self, options: Sequence[T]) -> T: ...


class RandomChooser:
    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def pick(self, options: Sequence[T]) -> T:
        return options[self.rng.randrange(len(options))]


class _HypothesisChooser:
    def __init__(self, draw: Callable[[Any], Any]) -> None:
        from hypothesis import strategies as st
        self.st = st
        self.draw = draw

    def integer(self, lo: int, hi: int) -> int:
        return int(self.draw(self.st.integers(lo, hi)))

    def pick(self, options: Sequence[T]) -> T:
        return options[self.integer(0, len(options) - 1)]


def hypothesis_chooser(draw: Callable[[Any], Any]) -> Chooser:
    """A chooser over hypothesis's ``draw`` (inside ``st.composite`` or ``data.draw``)."""
    return _HypothesisChooser(draw)


@dataclass
class Generated:
    text: str
    instance: str
    features: set[str] = field(default_factory=set)
    faults: frozenset[str] = frozenset()


@dataclass
class _Scope:
    chans: list[str]                  # names known to hold channels
    vals: list[str]                   # names that may hold anything (received)
    lock: tuple[str, str] | None = None


class _Gen:
    def __init__(self, c: Chooser, timed: bool = False) -> None:
        self.c = c
        self.timed = timed
        self.n = 0
        self.features: set[str] = set()
        self.used: set[str] = set()
        self.loops: list[str] = []        # the command loops' definitions

    def seconds(self) -> str:
        return self.c.pick(["0.5", "1.0", "2.0"])

    def fresh(self, base: str) -> str:
        self.n += 1
        return f"{base}{self.n}"

    def value(self, sc: _Scope) -> str:
        pool = sc.chans + sc.vals + ["True", "False"]
        return self.c.pick(pool)

    def chan(self, sc: _Scope) -> str | None:
        pool = sc.chans + [v for v in sc.vals if self.c.integer(0, 3) == 0]
        return self.c.pick(pool) if pool else None

    def proc(self, sc: _Scope, depth: int, budget: list[int]) -> str:
        """A process; ``budget`` bounds the number of prefixes overall."""
        if depth <= 0 or budget[0] <= 0:
            return self.c.pick(["0", "'drive"])
        budget[0] -= 1
        kinds = ["end", "cmd", "tau", "new", "send", "recv", "bcast", "brecv", "match",
                 "choice", "par", "repl", "query", "loop"]
        if self.timed:
            kinds += ["delay", "giveup", "tick"]
        if sc.lock is not None:
            kinds += ["lock", "lock"]
        kind = self.c.pick(kinds)
        c = self.c
        if kind == "end":
            return "0"
        if kind == "cmd":
            return f"'drive . {self.proc(sc, depth - 1, budget)}"
        if kind == "tau":
            return f"tau . {self.proc(sc, depth - 1, budget)}"
        if kind == "loop":
            # an endless command loop (inert: the reduced search freezes it)
            # beside the rest of the process
            self.features.add("command loop")
            name = self.fresh("Loop")
            delay = f"after({self.seconds()}) . " if self.timed and c.integer(0, 1) else ""
            self.loops.append(f"    {name} = 'drive . {delay}'keep_dist . {name}")
            return f"({name} || {self.proc(sc, depth - 1, budget)})"
        if kind == "delay":
            self.features.add("timeouts")
            return f"after({self.seconds()}) . {self.proc(sc, depth - 1, budget)}"
        if kind == "tick":
            self.features.add("timeouts")
            self.features.add("replication")
            return f"!after({self.seconds()}) . {self.proc(sc, depth - 1, budget)}"
        if kind == "giveup":
            ch = self.chan(sc)
            if ch is None:
                return f"after({self.seconds()}) . {self.proc(sc, depth - 1, budget)}"
            self.features.add("timeouts")
            args = [self.value(sc) for _ in range(c.integer(0, 1))]
            obj = f"<{', '.join(args)}>" if args else ""
            return (f"('{ch}{obj} . {self.proc(sc, depth - 1, budget)} + "
                    f"after({self.seconds()}) . {self.proc(sc, depth - 1, budget)})")
        if kind == "query":
            v = self.fresh("i")
            return f"get_id({v}) . {self.proc(_Scope(sc.chans, sc.vals + [v], sc.lock), depth - 1, budget)}"
        if kind == "new":
            x = self.fresh("n")
            self.features.add("fresh")
            return f"(new {x})({self.proc(_Scope(sc.chans + [x], sc.vals, sc.lock), depth, budget)})"
        if kind in ("send", "recv", "repl"):
            ch = self.chan(sc)
            if ch is None:
                return f"(new {self.fresh('n')}) 0"
            if kind == "send":
                args = [self.value(sc) for _ in range(c.integer(0, 2))]
                if any(a in sc.chans for a in args):
                    self.features.add("name passing")
                obj = f"<{', '.join(args)}>" if args else ""
                return f"'{ch}{obj} . {self.proc(sc, depth - 1, budget)}"
            binds = [self.fresh("y") for _ in range(c.integer(0, 2))]
            inner = _Scope(sc.chans, sc.vals + binds, sc.lock)
            pre = f"{ch}({', '.join(binds)})" if binds else ch
            if kind == "repl":
                self.features.add("replication")
                return f"!{pre} . {self.proc(inner, depth - 1, budget)}"
            return f"{pre} . {self.proc(inner, depth - 1, budget)}"
        if kind == "bcast":
            self.features.add("broadcast")
            args = [c.pick(sc.chans or ["True"])] if c.integer(0, 3) else []
            obj = f"<{', '.join(args)}>" if args else ""
            return f"'b{obj} . {self.proc(sc, depth - 1, budget)}"
        if kind == "brecv":
            self.features.add("broadcast")
            x = self.fresh("x")
            inner = _Scope(sc.chans, sc.vals + [x], sc.lock)
            if c.integer(0, 2) == 0:
                self.features.add("replication")
                return f"!r({x}) . {self.proc(inner, depth - 1, budget)}"
            return f"r({x}) . {self.proc(inner, depth - 1, budget)}"
        if kind == "match":
            names = sc.chans + sc.vals
            if not names:
                return f"tau . {self.proc(sc, depth - 1, budget)}"
            self.features.add("match")
            subj = c.pick(names)
            pat = c.pick(["True", "False", self.value(sc)])
            arms = f"{pat} => {self.proc(sc, depth - 1, budget)}"
            if c.integer(0, 1):
                arms += f", _ => {self.proc(sc, depth - 1, budget)}"
            return f"{subj}:[{arms}]"
        if kind == "choice":
            self.features.add("choice")
            branches = []
            for k in range(c.integer(2, 3)):
                if k and self.timed and c.integer(0, 3) == 0:
                    self.features.add("timeouts")
                    branches.append(f"after({self.seconds()}) . {self.proc(sc, depth - 1, budget)}")
                    continue
                if c.integer(0, 4) == 0:
                    # a broadcast input as a branch: the broadcast commits the choice
                    self.features.add("broadcast")
                    self.features.add("broadcast in a choice")
                    x = self.fresh("x")
                    inner = _Scope(sc.chans, sc.vals + [x], sc.lock)
                    branches.append(f"r({x}) . {self.proc(inner, depth - 1, budget)}")
                    continue
                ch = self.chan(sc)
                if ch is None or c.integer(0, 3) == 0:
                    branches.append(f"tau . {self.proc(sc, depth - 1, budget)}")
                    continue
                binds = [self.fresh("y") for _ in range(c.integer(0, 1))]
                pre = f"{ch}({', '.join(binds)})" if binds else ch
                branches.append(f"{pre} . {self.proc(_Scope(sc.chans, sc.vals + binds, sc.lock), depth - 1, budget)}")
            return "(" + " + ".join(branches) + ")"
        if kind == "par":
            return f"({self.proc(sc, depth - 1, budget)} || {self.proc(sc, depth - 1, budget)})"
        # a client session of the lock: take it, commit past a True arm, give it back
        assert sc.lock is not None
        acq, rel = sc.lock
        self.features.add("locks")
        flag = c.pick(["True", "True", "False"] + sc.vals)
        sess = c.pick(["Session", "Session", "Linger"])
        self.used.add(sess)
        body = self.proc(sc, depth - 1, budget)
        return f"({sess}({acq}, {rel}, {flag}) || {body})"

    def behavior(self, name: str, depth: int, size: int) -> str:
        sc = _Scope([], [])
        defs = []
        if self.c.integer(0, 2) == 0:
            acq, rel = self.fresh("acq"), self.fresh("rel")
            defs.append(f"    Lock({acq}, {rel}) = {acq} . {rel} . Lock({acq}, {rel})")
            self.used = set()
            body = self.proc(_Scope([acq, rel], [], (acq, rel)), depth, [size])
            clients = [body]
            if self.c.integer(0, 1):
                clients.append(self.proc(_Scope([acq, rel], [], (acq, rel)), depth, [size]))
            top = f"(new {acq}, {rel})(Lock({acq}, {rel}) || " + " || ".join(clients) + ")"
            # a session commits past the True arm; Session gives the lock back as
            # its last step, Linger does one more command after it
            if "Session" in self.used:
                defs.append("    Session(a, g, f) = 'a . f:[True => 'g, _ => 'g]")
            if "Linger" in self.used:
                defs.append("    Linger(a, g, f) = 'a . f:[True => 'g . 'drive, _ => 'g]")
        else:
            top = self.proc(sc, depth, [size])
        defs.append(f"    {name} = {top}")
        defs += self.loops
        self.loops = []
        return "behavior " + name + " {\n" + "\n".join(defs) + "\n}\n"


FAULTS: tuple[frozenset[str], ...] = (
    frozenset(), frozenset(), frozenset(), frozenset({"loss"}), frozenset({"loss"}),
    frozenset({"crash"}), frozenset({"loss", "crash"}))


def generate(c: Chooser, *, depth: int = 4, size: int = 6, timed: bool = True,
             faults: bool = True) -> Generated:
    """One spec and instance (see the module doc); ``timed`` lets half of
    the specs use timeouts, ``faults`` draws the faults to verify under
    (none for three sevenths of the specs; with crash, two vehicles at most)."""
    g = _Gen(c, timed and c.integer(0, 1) == 1)
    followers = c.integer(0, 2)
    text = "# generated by picc.verify.gen\n" + g.behavior("Leader", depth, size)
    if followers:
        text += g.behavior("Follower", depth, size)
    chosen = c.pick(FAULTS) if faults else frozenset()
    if "crash" in chosen:
        # a crash multiplies SPIN's state space (every point where each vehicle
        # may stop): two vehicles at most
        followers = min(followers, 1)
    instance = "Leader" + (f", Follower x{followers}" if followers else "")
    if chosen:
        g.features |= {f"fault {f}" for f in sorted(chosen)}
    return Generated(text, instance, g.features, chosen)


__all__ = ["Chooser", "Generated", "RandomChooser", "generate", "hypothesis_chooser"]
