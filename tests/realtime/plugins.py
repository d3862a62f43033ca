"""Plug-in observation sources and command sinks for ``picc run`` (tests)."""

from __future__ import annotations

import json
import os
import time
from typing import Any


class Slow:
    """Fixed observations; every ``every``-th period takes ``load_s`` (an
    artificial load: the period overruns when ``load_s`` exceeds it)."""

    def __init__(self, every: int, load_s: float) -> None:
        self.every, self.load_s, self.k = every, load_s, 0
        self.loaded = 0

    def tick(self, now: float) -> None:
        self.k += 1
        if self.k % self.every == 0:
            self.loaded += 1
            time.sleep(self.load_s)

    def observe(self, name: str, *args: object) -> float:
        return {"speed": 20.0, "dist_x": 10.0, "dist_y": 0.0}[name]


def slow(ctx: Any) -> Slow:
    """Every 4th period sleeps 2.5 control periods."""
    return Slow(4, 2.5 * ctx.period_s)


def record(ctx: Any):
    """A sink appending (now, mode, commands) to $PICC_TEST_SINK as JSON lines."""
    path = os.environ["PICC_TEST_SINK"]

    def sink(now: float, out: Any) -> None:
        with open(path, "a", encoding="utf-8") as f:
            f.write(json.dumps([now, ctx.address, out.mode, [c[0] for c in out.commands]]) + "\n")
    return sink


def not_a_source(ctx: Any) -> object:
    return object()


class Failing:
    """Raises in its third period, as a broken sensor driver might."""

    def __init__(self) -> None:
        self.k = 0

    def tick(self, now: float) -> None:
        self.k += 1
        if self.k == 3:
            raise OSError("sensor bus unplugged")

    def observe(self, name: str, *args: object) -> float:
        return 0.0


def failing(ctx: Any) -> Failing:
    return Failing()
