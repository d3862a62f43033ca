"""Requirements in Signal Temporal Logic over a run's trace, monitored with rtamt.

A requirement is an STL formula in rtamt's syntax (``always (gap >= 2.0)``,
``eventually[0:40] (all_joined)``, ``always ((speed_L < 5) implies
eventually[0:3] (speed_F1 < 5))``) over the signals :func:`signals` makes
from the trace, one sample per control period; time bounds are in seconds.
Its **robustness** is rtamt's quantitative semantics at time 0: positive when
the run satisfies the formula, by that margin in the signal's unit, negative
when it violates it.  The signals are documented in ``docs/campaigns.md``
("Signals"):

* ``gap``: the least forward gap of any vehicle [m] (the range sensor's gap to
  the vehicle ahead that overlaps it laterally; a vehicle that sees nothing
  ahead counts as ``sensors.laser_range_m``);
* ``gap_V``, ``speed_V``, ``accel_V``: vehicle V's gap [m], speed [m/s] and
  acceleration [m/s²] (V's name with every character other than a letter, a
  digit or ``_`` written ``_``: ``p1.0`` gives ``gap_p1_0``);
* ``headway``: the least time headway gap / speed [s] of the moving vehicles
  (capped at 100 s);
* ``joined``: how many of the scenario's joiners are Followers;
* ``all_joined``: +1 while every joiner is a Follower, −1 otherwise (so that
  ``eventually[0:40] (all_joined)`` is +1 or −1);
* ``no_collision``: +1 until the run's first collision, −1 from then on.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from picc.sim.loop import Result

GLOBAL_SIGNALS = ("gap", "headway", "joined", "all_joined", "no_collision")
PER_VEHICLE = ("gap", "speed", "accel")
HEADWAY_CAP_S = 100.0


def ident(name: str) -> str:
    """A vehicle name as it appears in signal names."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


def signal_names(vehicles: Iterable[str]) -> list[str]:
    """Every signal a scenario with these vehicles offers."""
    out = list(GLOBAL_SIGNALS)
    for v in vehicles:
        out.extend(f"{p}_{ident(v)}" for p in PER_VEHICLE)
    return out


class RequirementError(ValueError):
    """A formula that does not parse, or names a signal the trace lacks."""


def _spec(formula: str, names: Sequence[str], period_s: float) -> Any:
    try:
        import rtamt
    except ImportError as e:      # pragma: no cover - rtamt is a declared dependency
        raise RequirementError("requirements need rtamt (pip install -e '.[campaign]')") from e
    spec = rtamt.StlDiscreteTimeSpecification()
    for n in names:
        spec.declare_var(n, "float")
    spec.set_sampling_period(round(period_s * 1e6), "us", 0.1)
    spec.spec = formula
    logging.disable(logging.WARNING)     # rtamt logs undeclared names on the root logger
    try:
        spec.parse()
    except KeyError as e:
        raise RequirementError(f"unknown signal `{e.args[0]}` (signals: gap, headway, joined, "
                               "all_joined, no_collision, gap_V, speed_V, accel_V for a "
                               "vehicle V)") from None
    except Exception as e:  # noqa: BLE001 - rtamt raises its own types, and antlr's
        msg = str(e).replace("RTAMT Exception:", "").strip()
        msg = re.sub(r"\s*expecting \{.*\}\s*$", "", msg)
        raise RequirementError(f"not an STL formula: {msg or type(e).__name__}") from None
    finally:
        logging.disable(logging.NOTSET)
    return spec


def check(formula: str, vehicles: Iterable[str], period_s: float = 0.1) -> str | None:
    """None if ``formula`` is a requirement over these vehicles' signals, else why not."""
    if not formula.strip():
        return "an empty formula"
    try:
        _spec(formula, signal_names(vehicles), period_s)
    except RequirementError as e:
        return str(e)
    return None


def robustness(formula: str, times: Sequence[float], sigs: Mapping[str, Any],
               period_s: float) -> float:
    """The robustness of ``formula`` at time 0 over sampled signals."""
    spec = _spec(formula, list(sigs), period_s)
    data: dict[str, Any] = {"time": [float(t) for t in times]}
    for n in sorted(spec.free_vars):
        data[n] = [float(x) for x in sigs[n]]
    out = spec.evaluate(data)
    return float(out[0][1])


def signals(r: Result) -> tuple[list[float], dict[str, np.ndarray]]:
    """The trace's signals (module doc), one sample per control period."""
    sc = r.scenario
    t = list(r.trace.t)
    cap = sc.laser_range_m
    gap = np.array(r.trace.cols["gap"], dtype=float) if t else np.zeros((0, len(r.names)))
    gap = np.where(np.isfinite(gap), gap, cap)
    v = r.trace.array("v") if t else np.zeros_like(gap)
    a = r.trace.array("a") if t else np.zeros_like(gap)
    out: dict[str, np.ndarray] = {}
    out["gap"] = gap.min(axis=1) if gap.size else np.zeros(len(t))
    with np.errstate(divide="ignore", invalid="ignore"):
        hw = np.where(v > 0.1, gap / np.maximum(v, 1e-9), HEADWAY_CAP_S)
    out["headway"] = np.minimum(hw, HEADWAY_CAP_S).min(axis=1) if hw.size else np.zeros(len(t))
    joiners = [i for i, veh in enumerate(sc.vehicles) if veh.role == "Joiner"]
    joined = np.array([sum(1 for i in joiners if roles[i] == "Follower")
                       for roles in r.trace.role], dtype=float)
    out["joined"] = joined
    out["all_joined"] = np.where(joined >= len(joiners), 1.0, -1.0)
    first = min((c[0] for c in r.metrics.collisions), default=math.inf)
    out["no_collision"] = np.where(np.asarray(t) < first - 1e-9, 1.0, -1.0)
    for i, name in enumerate(r.names):
        k = ident(name)
        out[f"gap_{k}"] = gap[:, i]
        out[f"speed_{k}"] = v[:, i]
        out[f"accel_{k}"] = a[:, i]
    return t, out


def evaluate(r: Result) -> dict[str, dict[str, Any]]:
    """Each of the scenario's requirements: its formula, robustness and verdict."""
    reqs: dict[str, str] = getattr(r.scenario, "requirements", {}) or {}
    if not reqs:
        return {}
    t, sigs = signals(r)
    out = {}
    for name, formula in reqs.items():
        rob = robustness(formula, t, sigs, r.scenario.control_period_s)
        out[name] = {"formula": formula,
                     "robustness": rob if math.isfinite(rob) else None,
                     "satisfied": bool(rob > 0) if math.isfinite(rob) else rob > 0}
    return out
