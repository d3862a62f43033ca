"""Where ``picc run`` takes its observations from and sends its commands to.

Observation sources (``--observations``):

* ``static:NAME=VALUE,...`` — fixed values (``static:speed=25,dist_x=10,dist_y=0``);
* ``replay:TRACE.csv`` — a trace ``picc simulate --out`` wrote, replayed on the
  clock (``--replay-speed`` trace seconds per second): at ``now`` every vehicle
  is where the trace has it at the last row not after ``now · speed``, and the
  guards read it through the simulator's own sensor model (beacons without
  loss, the forward range sensor), the ``join_ok`` service is answered by the
  simulator's join rule — the vehicle sees what it saw in the recorded run.
  Needs the scenario the trace came from (``picc run SCENARIO.toml --vehicle``);
* ``MODULE:FUNCTION`` — your own: ``FUNCTION(context)`` returns an object
  with ``observe(name, *args) -> float`` and, optionally, ``tick(now)``
  (called at the start of every period), ``answer(name, args) -> tuple | None``
  (service requests) and ``close()``.  ``context`` is a :class:`Context`.

Command sinks (``--commands``): ``jsonl:PATH`` (``jsonl:-``: stdout) writes one
JSON line per period (:func:`command_record`); ``MODULE:FUNCTION`` calls
``FUNCTION(context)`` once and the callable it returns with ``(now, output)``
every period (``output`` is the ``picc.runtime.StepOutput``).

``MODULE`` is imported from ``sys.path`` and the current directory.
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from picc.runtime.io import StaticObservations, StepOutput
from picc.runtime.values import Value, show


class SourceError(ValueError):
    """A source or sink that cannot be set up; the message says why."""


@dataclass(frozen=True)
class Context:
    """What a plug-in source or sink is told about the vehicle it serves."""

    address: int
    role: str
    period_s: float
    name: str | None = None                  # the vehicle's name in the scenario
    scenario: Any = None                     # picc.sim.scenario.Scenario, or None
    options: dict[str, str] = field(default_factory=dict)


def load_callable(text: str, what: str) -> Callable[..., Any]:
    """``MODULE:FUNCTION`` imported (with the current directory on ``sys.path``)."""
    module, _, name = text.partition(":")
    if not module or not name:
        raise SourceError(f"{what} {text!r}: expected MODULE:FUNCTION")
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        mod = importlib.import_module(module)
    except Exception as e:  # noqa: BLE001 - any import failure is the user's to read
        raise SourceError(f"{what} {text!r}: cannot import {module!r}: "
                          f"{type(e).__name__}: {e}") from None
    fn = getattr(mod, name, None)
    if not callable(fn):
        raise SourceError(f"{what} {text!r}: {module!r} has no callable {name!r}")
    return fn


def static(text: str) -> StaticObservations:
    """``NAME=VALUE,...`` as fixed observations."""
    values: dict[object, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, val = part.partition("=")
        try:
            if not sep:
                raise ValueError
            values[key.strip()] = float(val)
        except ValueError:
            raise SourceError(f"--observations static:{text}: expected NAME=NUMBER pairs "
                              f"such as speed=25,dist_x=10 (not {part!r})") from None
    if not values:
        raise SourceError("--observations static: names no observation")
    return StaticObservations(values)


def observations(text: str, ctx: Context, replay_speed: float = 1.0) -> Any:
    """The source ``--observations`` names."""
    kind, sep, rest = text.partition(":")
    if kind == "static" and sep:
        return static(rest)
    if kind == "replay" and sep:
        if ctx.scenario is None or ctx.name is None:
            raise SourceError("--observations replay: needs the scenario the trace came "
                              "from: picc run SCENARIO.toml --vehicle NAME")
        return Replay(rest, ctx.scenario, ctx.name, replay_speed)
    src = load_callable(text, "--observations")(ctx)
    if not callable(getattr(src, "observe", None)):
        raise SourceError(f"--observations {text!r}: what it returned has no "
                          "observe(name, *args) method")
    return src


def command_record(now: float, out: StepOutput) -> dict[str, Any]:
    """One period's output as the JSON sink writes it."""
    def law(call: Any) -> dict[str, Any]:
        return {"law": call.law, "target": show(call.target) if call.target is not None
                else None}
    return {"t_s": round(now, 6), "role": out.role, "automaton": out.automaton,
            "mode": out.mode, "longitudinal": law(out.longitudinal),
            "lateral": law(out.lateral),
            "commands": [[name, [show(v) for v in args]] for name, args in out.commands]}


class JsonLinesSink:
    """Writes :func:`command_record` lines to a file (or stdout)."""

    def __init__(self, out: TextIO) -> None:
        self.out = out

    def __call__(self, now: float, out: StepOutput) -> None:
        self.out.write(json.dumps(command_record(now, out)) + "\n")
        self.out.flush()


def sink(text: str, ctx: Context) -> tuple[Callable[[float, StepOutput], object], Any]:
    """The sink ``--commands`` names, and the file to close (or None)."""
    kind, sep, rest = text.partition(":")
    if kind == "jsonl" and sep:
        if rest == "-":
            return JsonLinesSink(sys.stdout), None
        try:
            f = open(rest, "w", encoding="utf-8")  # noqa: SIM115 - the caller closes it
        except OSError as e:
            raise SourceError(f"--commands {text}: cannot write: {e.strerror or e}") from None
        return JsonLinesSink(f), f
    fn = load_callable(text, "--commands")(ctx)
    if not callable(fn):
        raise SourceError(f"--commands {text!r}: what it returned is not callable")
    return fn, None


# ------------------------------------------------------------------- replay
TRACE_COLUMNS = ("time_s", "vehicle", "role", "s_m", "d_m", "speed_m_s", "accel_m_s2",
                 "accel_cmd_m_s2")


class Replay:
    """A recorded trace as the world of one vehicle (see the module docstring)."""

    def __init__(self, path: str, scenario: Any, name: str, speed: float = 1.0) -> None:
        from picc.sim.joinrule import JoinRule, target_lanes
        from picc.sim.sensors import Sensing, VehicleObservations
        if not speed > 0 or not math.isfinite(speed):
            raise SourceError(f"--replay-speed must be > 0 (got {speed:g})")
        vs = scenario.vehicles
        names = [v.name for v in vs]
        if name not in names:
            raise SourceError(f"no vehicle {name!r} in the scenario (it has {', '.join(names)})")
        self.i = names.index(name)
        self.speed = speed
        self.t, cols = _read_trace(path, names)
        self.s, self.d, self.v, self.a, self.u, self.lead = cols
        self.sensing = Sensing(
            scenario.road, np.array([v.car.front_m for v in vs]),
            np.array([v.car.rear_overhang_m for v in vs]), np.array([v.car.width_m for v in vs]),
            np.array([v.group for v in vs], dtype=np.int64),
            np.array([v.address for v in vs], dtype=np.int64), scenario.radio_range_m,
            scenario.laser_range_m, 0.0, np.random.default_rng(0))
        self.obs = VehicleObservations(self.sensing, self.i)
        self.rule = JoinRule(self.sensing, target_lanes(vs))
        self.row = -1
        self.tick(0.0)

    def tick(self, now: float) -> None:
        p = max(0, int(np.searchsorted(self.t, now * self.speed + 1e-9, side="right")) - 1)
        if p == self.row:
            return
        self.row = p
        t = float(self.t[p])
        sen = self.sensing
        sen.beacon(t, self.s[p], self.d[p], self.v[p], self.a[p], self.u[p], self.lead[p])
        sen.update(t, self.s[p], self.d[p], self.v[p])
        sen.scan()

    @property
    def trace_time(self) -> float:
        return float(self.t[self.row])

    @property
    def end_s(self) -> float:
        """The trace's last time, in seconds of the clock."""
        return float(self.t[-1]) / self.speed

    def observe(self, name: str, *args: object) -> float:
        return self.obs.observe(name, *args)

    def answer(self, name: str, args: tuple[Value, ...]) -> tuple[Value, ...] | None:
        if name in ("join_ok", "check_join"):
            return self.rule.answer(self.i, self.trace_time, args)
        return None


def _read_trace(path: str, names: list[str]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise SourceError(f"--observations replay:{path}: cannot read: {e.strerror or e}") \
            from None
    if not rows or any(c not in rows[0] for c in TRACE_COLUMNS):
        raise SourceError(f"--observations replay:{path}: not a picc simulate trace (it needs "
                          f"the columns {', '.join(TRACE_COLUMNS)})")
    times = sorted({float(r["time_s"]) for r in rows})
    index = {t: k for k, t in enumerate(times)}
    col = {n: j for j, n in enumerate(names)}
    shape = (len(times), len(names))
    s, d, v, a, u = (np.full(shape, np.nan) for _ in range(5))
    lead = np.zeros(shape, dtype=bool)
    seen = set()
    for line, r in enumerate(rows, start=2):
        j = col.get(r["vehicle"])
        if j is None:
            raise SourceError(f"{path}:{line}: vehicle {r['vehicle']!r} is not in the scenario")
        try:
            k = index[float(r["time_s"])]
            s[k, j], d[k, j], v[k, j] = float(r["s_m"]), float(r["d_m"]), float(r["speed_m_s"])
            a[k, j], u[k, j] = float(r["accel_m_s2"]), float(r["accel_cmd_m_s2"])
        except ValueError as e:
            raise SourceError(f"{path}:{line}: not a number: {e}") from None
        lead[k, j] = r["role"] == "Leader"
        seen.add(j)
    missing = [names[j] for j in range(len(names)) if j not in seen]
    if missing:
        raise SourceError(f"--observations replay:{path}: the trace has no rows for "
                          f"{', '.join(missing)}")
    if np.isnan(s).any():
        raise SourceError(f"--observations replay:{path}: some vehicles miss rows at some times")
    return np.array(times), (s, d, v, a, u, lead)
