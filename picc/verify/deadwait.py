"""Dead choices: a thread at a choice whose every message branch can never
fire takes its timeout alone (a partial-order reduction; docs/verifier.md,
"Dead choices").

A choice ``'x<y> . P + after(t) . Q`` whose channel ``x`` no other thread can
ever receive on — every other thread that holds ``x`` holds it where it may
neither input on it nor pass it on, and no pending service request names
it — can only take its timeout, now or later: no step of any other thread
can make its output fire (to receive on ``x`` a thread must hold ``x`` at an
input, and the only threads that could hand ``x`` to one are the holders,
which by the analysis never send it), and the choice's own steps (the
timeout, a ``tau`` or a match branch) touch nothing but its thread.  Likewise
an input branch ``y(v)`` whose channel no other thread may send on (or pass
on), and whose name is no pending request's reply.  Such a choice is *dead*:
its remaining steps are local steps of its thread, independent of every
other step and enabled until taken, and the explorer treats them as it does
a ``tau`` (:meth:`picc.verify.explore.Explorer._thread_ample`): taken alone
when invisible (no commitment or broadcast readiness changes that another
thread could observe first), and under crash only when the crash absorbs
them (they change the thread alone, which a crash wipes).

On the robust platoon protocol these are the stale offers and waits of a
join: a follower's answers to a joiner that has moved on (it holds the
joiner's request channel only to offer on it, until its 10 s timeout), a
session waiting for a yes from a joiner that declined by silence, a joiner
waiting for answers from followers that crashed.  Untimed, each such timeout
could fire anywhere in the interleaving of the rest of the system; the
reduction fires it at once, which removes a factor of up to two per stale
session from the state space.

Which branches qualify: outputs and inputs on a channel (``Send``,
``Recv``), timeouts, ``tau`` and matches.  A choice with a broadcast input
or a signal input is never dead (a broadcast or the automaton may come).
"""

from __future__ import annotations

from typing import Any

from picc.runtime.ir import After, Match, Recv, Select, Send, Service, Tau
from picc.runtime.values import Chan
from picc.verify.model import Model
from picc.verify.state import SERV, THREADS, GState

SEND = 0
RECV = 1


class DeadChoices:
    """The static facts (per behavior and state) and the test of
    :func:`dead` for one model."""

    def __init__(self, model: Model) -> None:
        self.m = model
        # the slots whose value a thread there may yet receive on (Recv), or
        # output on (Send, or name as a service request's reply, which the
        # environment answers), or pass on in a message (escapes)
        recv = model.slot_flow(lambda op: {op.chan} if isinstance(op, Recv) else set())
        send = model.slot_flow(lambda op: {op.chan} if isinstance(op, Send)
                               else {op.reply} if isinstance(op, Service) else set())
        esc = model.escapes
        # a holder of a name in one of these slots may receive on it / send on it
        self.listens = {b: [recv[b][i] | xs[i] for i in range(len(xs))]
                        for b, xs in esc.items()}
        self.talks = {b: [send[b][i] | xs[i] for i in range(len(xs))]
                      for b, xs in esc.items()}
        # per state of a choice that may be dead: its message branches as
        # (SEND or RECV, channel slot); None: not a choice, or one with a
        # branch that is never dead (a broadcast or signal input)
        self.choices: dict[str, list[tuple[tuple[int, int], ...] | None]] = {}
        for b, bt in model.behaviors.items():
            row: list[tuple[tuple[int, int], ...] | None] = []
            for st in bt.states:
                row.append(self._branches(bt.states, st.op))
            self.choices[b] = row

    @staticmethod
    def _branches(states: Any, op: Any) -> tuple[tuple[int, int], ...] | None:
        if not isinstance(op, Select):
            return None
        out = []
        for b in op.branches:
            bop = states[b].op
            if isinstance(bop, Send):
                out.append((SEND, bop.chan))
            elif isinstance(bop, Recv):
                out.append((RECV, bop.chan))
            elif not isinstance(bop, (After, Tau, Match)):
                return None
        return tuple(out) if out else None

    def candidate(self, t: Any) -> bool:
        """Whether a thread at ``t``'s state could be at a dead choice."""
        return self.choices[t[0]][t[1]] is not None

    def dead(self, state: GState, a: int, i: int, t: Any) -> bool:
        """Whether thread ``i`` of vehicle ``a`` (``t``) is at a dead choice
        in ``state``: no other thread may ever take part in one of its
        message branches (see the module's text)."""
        branches = self.choices[t[0]][t[1]]
        if branches is None:
            return False
        frame = t[2]
        for kind, slot in branches:
            c = frame[slot] if slot < len(frame) else None
            if type(c) is not Chan:
                continue                     # no name: the branch never fires
            uses = self.listens if kind == SEND else self.talks
            for d, veh in enumerate(state):
                for sv in veh[SERV]:
                    if sv[1] == c or c in sv[2]:
                        return False
                for j, u in enumerate(veh[THREADS]):
                    if j == i and d == a:
                        continue
                    uf = u[2]
                    if c not in uf:
                        continue
                    n = len(uf)
                    for k in uses[u[0]][u[1]]:
                        if k < n and uf[k] == c and type(uf[k]) is Chan:
                            return False
        return True


__all__ = ["DeadChoices"]
