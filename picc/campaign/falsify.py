"""Falsification: search a campaign's axes for the run with the lowest
robustness of one requirement, with scipy's differential evolution; each
generation's runs are evaluated at once, in parallel, on the Dask cluster.

The search space: a numeric range ``{ from, to }`` is searched continuously
(its ``steps`` are ignored), an integer range (seeds) over its integers, and
an array of values or a set of variants by index.  The budget is the number
of simulations: a population of P (default: 4 per axis plus 4, at least 5,
at most a third of the budget) evolves for ``budget // P - 1`` generations,
from a seeded Latin hypercube; runs the search asks for twice are simulated
once.  A run that fails counts as +inf (it is no counterexample) and is
reported."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .engine import base_of, execute
from .spec import Axis, Campaign, Run


@dataclass
class Outcome:
    requirement: str
    robustness: float
    values: dict[str, Any]
    overrides: dict[str, Any]
    evaluations: list[tuple[dict[str, Any], float, str | None]] = field(default_factory=list)
    simulations: int = 0
    population: int = 0
    generations: int = 0


def _bounds(axes: list[Axis]) -> tuple[list[tuple[float, float]], np.ndarray]:
    bounds, integral = [], []
    for a in axes:
        if a.kind == "range":
            bounds.append((a.lo, a.hi))
            integral.append(False)
        elif a.kind == "int":
            bounds.append((float(a.lo), float(a.hi)))
            integral.append(True)
        else:
            bounds.append((0.0, float(len(a.sweep_values) - 1)))
            integral.append(True)
    return bounds, np.array(integral, dtype=bool)


def decode(axes: list[Axis], x: np.ndarray) -> tuple[Any, ...]:
    out: list[Any] = []
    for a, v in zip(axes, x):
        if a.kind == "range":
            out.append(float(min(max(v, a.lo), a.hi)))
        elif a.kind == "int":
            out.append(int(min(max(round(v), a.lo), a.hi)))
        else:
            vals = a.sweep_values
            out.append(vals[int(min(max(round(v), 0), len(vals) - 1))])
    return tuple(out)


def search(c: Campaign, requirement: str, budget: int, client: Any | None, *,
           population: int | None = None, seed: int = 0,
           on_record: Callable[[dict[str, Any]], None] | None = None,
           stop: threading.Event | None = None) -> Outcome:
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc

    axes = c.falsify.axes if c.falsify.axes is not None else c.axes
    if not axes:
        raise ValueError("the campaign has no axes to search")
    col = f"req_{requirement}"
    base = base_of(c)
    bounds, integral = _bounds(axes)
    dim = len(axes)
    pop = population or max(5, min(4 * dim + 4, budget // 3))
    pop = min(pop, budget)
    gens = max(0, budget // pop - 1)
    lhs = qmc.LatinHypercube(d=dim, rng=np.random.default_rng(seed)).random(pop)
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    init = lo + lhs * (hi - lo)
    seen: dict[str, float] = {}
    out = Outcome(requirement, math.inf, {}, {}, population=pop, generations=gens)

    def evaluate_batch(_func: Any, xs: Any) -> list[float]:
        runs: list[Run] = []
        order: list[str] = []
        for x in xs:
            values = decode(axes, np.asarray(x))
            ov = dict(c.fixed)
            for a, v in zip(axes, values):
                ov.update(a.overrides(v))
            key = c.run_key(ov)
            order.append(key)
            if key not in seen and all(r.key != key for r in runs):
                runs.append(Run(out.simulations + len(runs), values, ov, key))
        got: dict[str, dict[str, Any]] = {}

        def keep(rec: dict[str, Any]) -> None:
            got[rec["key"]] = rec
            if on_record is not None:
                on_record(rec)
        execute(base, runs, client, keep, stop=stop)
        out.simulations += len(runs)
        for r in runs:
            rec = got.get(r.key, {})
            rob = rec.get(col) if rec.get("status") == "ok" else None
            f = float(rob) if isinstance(rob, (int, float)) else math.inf
            seen[r.key] = f
            named = {a.name: v for a, v in zip(axes, r.values)}
            out.evaluations.append((named, f, rec.get("error")))
            if f < out.robustness or not out.overrides:
                out.robustness, out.values, out.overrides = f, named, r.overrides
        return [seen[k] for k in order]

    differential_evolution(
        lambda x: math.inf, bounds, maxiter=gens, popsize=pop, init=init, polish=False,
        tol=0.0, atol=0.0, updating="deferred", workers=evaluate_batch, rng=seed,
        integrality=integral if integral.any() else None, mutation=(0.5, 1.0),
        recombination=0.7)
    return out
