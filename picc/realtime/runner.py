"""One vehicle's generated controller against the wall clock (``picc run``).

Each control period, at ``t0 + k·period`` on ``time.monotonic()``:

1. the observation source is brought to the present (``tick(now)``, if it has
   one); ``now`` is the time since the start [s];
2. the controller steps (``VehicleController.step(now, source)``): it takes in
   what its bus delivered, runs its π threads, steps its automaton on what the
   source reports, hands its frames to the bus;
3. service requests (``join_ok``) go to the source's ``answer(name, args)``;
   one it cannot answer is counted and logged, and stays pending;
4. the period's output goes to the command sink;
5. the π-level events, mode changes and overruns go to the event log.

An exception out of the source, the sink or the controller ends the run: the
report says which (``stopped_by``: ``error: ...``) and the log has an
``error`` record.

A period whose work (1–5) takes longer than the period is an **overrun**;
the next period then starts at once, and periods whose start has passed
entirely are **skipped** (counted) rather than run late in a burst.  The loop
sleeps on the stop event, so a stop request ends it within the period.
Nothing here is specific to a bus: the controller's endpoint is a
:class:`picc.can.endpoint.CanEndpoint` on any python-can bus.
"""

from __future__ import annotations

import json
import math
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from picc.runtime.io import StepOutput
from picc.runtime.trace import Event
from picc.runtime.values import Vid, show

Sink = Callable[[float, StepOutput], object]


@dataclass
class RunReport:
    """What a real-time run did."""

    address: int
    role_at_start: str
    role_at_end: str = ""
    automaton_at_end: str = ""
    mode_at_end: str = ""
    leader_at_end: int | None = None
    period_s: float = 0.0
    periods: int = 0
    overruns: int = 0
    skipped_periods: int = 0
    worst_step_s: float = 0.0
    median_step_s: float = 0.0
    wall_s: float = 0.0
    stopped_by: str = ""
    events: int = 0
    unanswered_requests: int = 0
    role_changes: list[tuple[float, str]] = field(default_factory=list)
    endpoint: dict[str, object] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)

    def text(self) -> str:
        ep = self.endpoint
        dropped = ep.get("dropped", {})
        n_dropped = sum(dropped.values()) if isinstance(dropped, dict) else 0
        changes = ", ".join(f"{r} at {t:.2f} s" for t, r in self.role_changes) or "none"
        leader = self.leader_at_end if self.leader_at_end is not None else "-"
        return "\n".join([
            (f"picc run: vehicle {self.address}, {self.role_at_start} -> {self.role_at_end} "
             f"({self.automaton_at_end}/{self.mode_at_end}), leader {leader}; "
             f"stopped by {self.stopped_by} after {self.wall_s:.2f} s"),
            (f"  periods: {self.periods} of {self.period_s * 1000:g} ms; overruns "
             f"{self.overruns} (worst step {self.worst_step_s * 1000:.2f} ms, median "
             f"{self.median_step_s * 1000:.2f} ms); skipped {self.skipped_periods}"),
            (f"  role changes: {changes}; π events {self.events}; unanswered service "
             f"requests {self.unanswered_requests}"),
            (f"  bus: frames sent {ep.get('frames_sent', 0)}, received "
             f"{ep.get('frames_received', 0)}, π messages delivered {ep.get('delivered', 0)}, "
             f"failed {ep.get('failed', 0)}, retransmissions {ep.get('retransmissions', 0)}, "
             f"dropped {n_dropped}"),
        ])


class EventLog:
    """The π-level events of the run as JSON lines (``docs/run.md``, "The event log")."""

    def __init__(self, out: TextIO | None) -> None:
        self.out = out

    def write(self, record: dict[str, Any]) -> None:
        if self.out is not None:
            self.out.write(json.dumps(record, default=str) + "\n")
            self.out.flush()

    def event(self, e: Event) -> None:
        self.write({"t_s": round(e.time, 6), "event": e.kind, "vehicle": e.vehicle,
                    "behavior": e.behavior, "state": e.state, "line": e.line,
                    "name": e.name, "chan": show(e.chan) if e.chan is not None else None,
                    "peer": e.peer, "values": [show(v) for v in e.values], "text": str(e)})


def _period(controller: Any, source: Any, tick: Any, answer: Any, sink: Sink | None,
            log: EventLog, rep: RunReport, now: float) -> StepOutput:
    """One period's work: source, controller, answers, sink, log."""
    if tick is not None:
        tick(now)
    out: StepOutput = controller.step(now, source)
    for req in out.requests:
        values = answer(req.name, req.args) if answer is not None else None
        if values is None:
            rep.unanswered_requests += 1
            log.write({"t_s": round(now, 6), "event": "unanswered", "name": req.name,
                       "values": [show(v) for v in req.args]})
        else:
            controller.answer(req.token, tuple(values))
    if sink is not None:
        sink(now, out)
    for e in out.events:
        log.event(e)
    rep.events += len(out.events)
    for ch in out.transitions:
        log.write({"t_s": round(now, 6), "event": "mode", "from": f"{ch.from_automaton}/"
                   f"{ch.from_mode}", "to": f"{ch.to_automaton}/{ch.to_mode}",
                   "reason": ch.reason, "signal": ch.signal})
    return out


def run(controller: Any, source: Any, *, period_s: float, stop: threading.Event,
        duration_s: float | None = None, sink: Sink | None = None,
        log: EventLog | None = None, clock: Callable[[], float] = time.monotonic,
        endpoint_stats: Callable[[], dict[str, object]] | None = None,
        start_at: float | None = None, delay_s: float = 0.0) -> RunReport:
    """Run ``controller`` every ``period_s`` until ``stop`` is set or
    ``duration_s`` has passed.  ``start_at`` (a ``time.time()`` value) puts time 0
    and the periods' grid there, so that processes on synchronised clocks share
    them; a process that starts after it joins the grid where it stands.  The
    controller's first period is the first at or after ``delay_s``."""
    log = log or EventLog(None)
    tick = getattr(source, "tick", None)
    answer = getattr(source, "answer", None)
    rep = RunReport(controller.address, controller.role, period_s=period_s)
    steps: list[float] = []
    t0 = clock()
    if start_at is not None:
        t0 += start_at - time.time()
    k = max(0, math.ceil((clock() - t0) / period_s), math.ceil(delay_s / period_s - 1e-9))
    role = controller.role
    out: StepOutput | None = None
    log.write({"t_s": 0.0, "event": "start", "vehicle": controller.address, "role": role,
               "period_s": period_s})
    while True:
        wait = t0 + k * period_s - clock()
        if wait > 0 and stop.wait(wait):
            rep.stopped_by = "signal"
            break
        if stop.is_set():
            rep.stopped_by = "signal"
            break
        start = clock()
        now = start - t0
        if duration_s is not None and now >= duration_s:
            rep.stopped_by = "duration"
            break
        try:
            out = _period(controller, source, tick, answer, sink, log, rep, now)
        except Exception as e:  # noqa: BLE001 - a plug-in's failure ends the run, reported
            rep.stopped_by = f"error: {type(e).__name__}: {e}"
            log.write({"t_s": round(now, 6), "event": "error", "error": rep.stopped_by})
            break
        if out.role != role:
            role = out.role
            rep.role_changes.append((round(now, 3), role))
        took = clock() - start
        steps.append(took)
        rep.periods += 1
        if took > period_s:
            rep.overruns += 1
            log.write({"t_s": round(now, 6), "event": "overrun", "took_s": round(took, 6),
                       "period_s": period_s})
        k += 1
        due = int((clock() - t0) / period_s)        # the period whose start passed last
        if due > k:
            rep.skipped_periods += due - k
            k = due
    rep.wall_s = clock() - t0
    rep.role_at_end = controller.role
    rep.automaton_at_end = out.automaton if out is not None else ""
    rep.mode_at_end = out.mode if out is not None else ""
    ldr = controller.leader
    rep.leader_at_end = ldr.addr if isinstance(ldr, Vid) else None
    rep.worst_step_s = max(steps, default=0.0)
    rep.median_step_s = statistics.median(steps) if steps else 0.0
    if endpoint_stats is not None:
        rep.endpoint = endpoint_stats()
    log.write({"t_s": round(rep.wall_s, 6), "event": "stop", "stopped_by": rep.stopped_by,
               "periods": rep.periods, "overruns": rep.overruns,
               "skipped_periods": rep.skipped_periods})
    return rep
