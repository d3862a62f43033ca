"""Campaign files (TOML): a base scenario, fixed overrides, axes, requirements
and the falsifier's settings.  Format: ``docs/campaigns.md``.

Problems are diagnostics ``path:line:col: error[C0xxx]: message``:
C0001 unreadable or not TOML, C0002 a missing key, C0003 a bad value, C0004 an
unknown key, C0005 no such scenario file, C0006 a dotted key that does not fit
the scenario.  The scenario each run makes is checked by the scenario reader
itself, run by run (its S0xxx errors become that run's error).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from picc import __version__
from picc.diagnostics import Diagnostics, SourceMap, Span
from picc.sim.tomlpos import Path as KeyPath
from picc.sim.tomlpos import key_positions, locate

from .overrides import OverrideError, apply, flatten, parse_path, set_value

TOP = ("campaign", "set", "axes", "requirements", "falsify")
CAMPAIGN_KEYS = ("name", "scenario")
FALSIFY_KEYS = ("requirement", "budget", "population", "seed", "axes")
ALIASES = {"seed": "scenario.seed", "duration_s": "scenario.duration_s"}
IMPORT = re.compile(r'^\s*import\s+"([^"]+)"', re.MULTILINE)


@dataclass(frozen=True)
class Axis:
    """One axis: its column name, what it sets, and its values.

    ``kind``: ``"list"`` (the values as given), ``"range"`` (numbers from
    ``lo`` to ``hi``: ``steps`` of them for a sweep, the whole interval for the
    falsifier), ``"int"`` (the integers ``lo`` … ``hi``) or ``"variants"``
    (named sets of overrides; the column holds the name)."""

    name: str
    path: str
    kind: str
    values: tuple[Any, ...] = ()
    lo: float = math.nan
    hi: float = math.nan
    labels: tuple[str, ...] = ()

    def overrides(self, value: Any) -> dict[str, Any]:
        """What this axis at ``value`` sets in the scenario."""
        if self.kind == "variants":
            return dict(self.values[self.labels.index(value)])
        return {self.path: value}

    @property
    def sweep_values(self) -> tuple[Any, ...]:
        return self.labels if self.kind == "variants" else self.values


@dataclass(frozen=True)
class Run:
    """One run of a campaign: its number, its axes' values, what it sets."""

    index: int
    values: tuple[Any, ...]
    overrides: dict[str, Any]
    key: str


@dataclass
class Falsify:
    requirement: str | None = None
    budget: int = 60
    population: int | None = None
    seed: int = 0
    axes: list[Axis] | None = None


@dataclass
class Campaign:
    path: str
    name: str
    scenario_path: str              # the base scenario, absolute
    base: dict[str, Any]            # its parsed TOML
    fixed: dict[str, Any]           # [set] (and [requirements]) as dotted overrides
    axes: list[Axis]
    requirements: dict[str, str]
    falsify: Falsify
    files: dict[str, str] = field(default_factory=dict)   # abs path -> text (scenario, spec, imports)
    digest: str = ""

    def runs(self) -> list[Run]:
        """Every combination of the axes' values, the first axis slowest."""
        out = []
        combos = itertools.product(*(a.sweep_values for a in self.axes)) if self.axes else [()]
        for i, values in enumerate(combos):
            ov = dict(self.fixed)
            for a, v in zip(self.axes, values):
                ov.update(a.overrides(v))
            out.append(Run(i, tuple(values), ov, self.run_key(ov)))
        return out

    def run_key(self, overrides: dict[str, Any]) -> str:
        h = hashlib.sha256(self.digest.encode())
        h.update(json.dumps(overrides, sort_keys=True, default=str).encode())
        return h.hexdigest()[:20]

    def scenario_data(self, overrides: dict[str, Any]) -> dict[str, Any]:
        return apply(self.base, overrides)


class _Reader:
    def __init__(self, path: str, text: str, diags: Diagnostics) -> None:
        self.path = path
        self.diags = diags
        self.pos = key_positions(text)

    def err(self, code: str, where: KeyPath, message: str) -> None:
        line, col, n = locate(self.pos, where)
        self.diags.error(code, message, Span(self.path, line, col, line, col + max(n, 1)))

    def known(self, table: dict[str, Any], where: KeyPath, keys: tuple[str, ...]) -> None:
        for k in table:
            if k not in keys:
                self.err("C0004", (*where, k), f"unknown key `{k}` (known here: {', '.join(keys)})")

    def table(self, data: dict[str, Any], key: str, where: KeyPath = ()) -> dict[str, Any]:
        v = data.get(key, {})
        if not isinstance(v, dict):
            self.err("C0003", (*where, key), f"`{key}` must be a table")
            return {}
        return v


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _axes(r: _Reader, table: dict[str, Any], where: KeyPath, base: dict[str, Any]) -> list[Axis]:
    out: list[Axis] = []

    def walk(t: dict[str, Any], prefix: str, at: KeyPath) -> None:
        for k, spec in t.items():
            name = f"{prefix}.{k}" if prefix else str(k)
            here = (*at, k)
            if isinstance(spec, dict) and not ({"from", "to", "steps", "step", "variants"} & set(spec)):
                walk(spec, name, here)
                continue
            axis = _axis(r, name, spec, here)
            if axis is None:
                continue
            for ov in ([axis.overrides(lb) for lb in axis.labels] if axis.kind == "variants"
                       else [{axis.path: (axis.values or (axis.lo,))[0]}]):
                for path, value in ov.items():
                    try:
                        set_value(apply(base, {}), path, value)
                    except OverrideError as e:
                        r.err("C0006", here, f"axis `{name}`: {e}")
            out.append(axis)

    walk(table, "", where)
    return out


def _tidy(x: float) -> float:
    """A range's value without the last bits of rounding (0.1, not 0.09999999999999999)."""
    return float(f"{x:.12g}")


def _axis(r: _Reader, name: str, spec: Any, at: KeyPath) -> Axis | None:
    path = ALIASES.get(name, name)
    if not (isinstance(spec, dict) and "variants" in spec):
        try:
            parse_path(path)
        except OverrideError as e:
            r.err("C0006", at, f"axis `{name}`: {e}")
            return None
    if isinstance(spec, list):
        if not spec:
            r.err("C0003", at, f"axis `{name}` has no values")
            return None
        return Axis(name, path, "list", tuple(spec))
    if not isinstance(spec, dict):
        r.err("C0003", at, f"axis `{name}` must be an array of values, a range "
              "{ from = .., to = .., steps = .. } or { variants = { NAME = { key = value } } }")
        return None
    if "variants" in spec:
        vs = spec["variants"]
        if set(spec) != {"variants"} or not isinstance(vs, dict) or not vs \
                or not all(isinstance(v, dict) for v in vs.values()):
            r.err("C0003", at, f"axis `{name}`: `variants` must be a table of named tables of "
                  "dotted keys, e.g. [axes.mix.variants.czero_tail] \"vehicles[8].car\" = \"czero\"")
            return None
        labels = tuple(vs)
        values = tuple(flatten(vs[lb]) for lb in labels)
        for lb, ov in zip(labels, values):
            for p in ov:
                try:
                    parse_path(p)
                except OverrideError as e:
                    r.err("C0006", (*at, "variants", lb), f"axis `{name}` variant `{lb}`: {e}")
                    return None
        return Axis(name, path, "variants", values, labels=labels)
    r.known(spec, at, ("from", "to", "steps", "step"))
    for key in ("from", "to"):
        if key not in spec:
            r.err("C0002", at, f"axis `{name}`: a range needs `{key}`")
            return None
        if not _num(spec[key]):
            r.err("C0003", (*at, key), f"axis `{name}`: `{key}` must be a number")
            return None
    lo: Any = spec["from"]
    hi: Any = spec["to"]
    if hi < lo:
        r.err("C0003", (*at, "to"), f"axis `{name}`: `to` ({hi:g}) is below `from` ({lo:g})")
        return None
    steps, step = spec.get("steps"), spec.get("step")
    if steps is not None and step is not None:
        r.err("C0003", at, f"axis `{name}`: give `steps` or `step`, not both")
        return None
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1 or steps > 1_000_000:
            r.err("C0003", (*at, "steps"), f"axis `{name}`: `steps` must be an integer >= 1")
            return None
        vals = tuple(_tidy(lo + (hi - lo) * k / (steps - 1)) if steps > 1 else float(lo)
                     for k in range(steps))
        return Axis(name, path, "range", vals, float(lo), float(hi))
    if step is not None:
        if not _num(step) or step <= 0:
            r.err("C0003", (*at, "step"), f"axis `{name}`: `step` must be a number > 0")
            return None
        n = math.floor((hi - lo) / step + 1e-9) + 1
        if n > 1_000_000:
            r.err("C0003", (*at, "step"), f"axis `{name}`: {n} values; at most 1,000,000")
            return None
        if all(isinstance(x, int) for x in (lo, hi, step)):
            return Axis(name, path, "int", tuple(lo + k * step for k in range(n)), lo, hi)
        return Axis(name, path, "range", tuple(_tidy(lo + k * step) for k in range(n)),
                    float(lo), float(hi))
    if isinstance(lo, int) and isinstance(hi, int):
        if hi - lo >= 1_000_000:
            r.err("C0003", at, f"axis `{name}`: {hi - lo + 1} values; at most 1,000,000")
            return None
        return Axis(name, path, "int", tuple(range(lo, hi + 1)), lo, hi)
    # a continuous interval: the falsifier searches it; a sweep needs steps
    return Axis(name, path, "range", (), float(lo), float(hi))


def _spec_overrides(axes: list[Axis]) -> list[dict[str, Any]]:
    """The overrides of the axes' values that name another spec (an axis over
    `scenario.spec`, or variants that set it): their specs go to the workers too."""
    out = []
    for a in axes:
        if a.kind in ("list", "variants"):
            for v in a.sweep_values:
                ov = a.overrides(v)
                if isinstance(ov.get("scenario.spec"), str):
                    out.append(ov)
    return out


def _bundle(scenario_path: str, data: dict[str, Any]) -> dict[str, str]:
    """The files a run needs on a worker: the spec and what it imports."""
    files: dict[str, str] = {}
    sc = data.get("scenario", {})
    spec = sc.get("spec") if isinstance(sc, dict) else None
    if not isinstance(spec, str):
        return files
    todo = [os.path.normpath(os.path.join(os.path.dirname(scenario_path), spec))]
    while todo:
        p = todo.pop()
        if p in files or not os.path.isfile(p):
            continue
        try:
            text = Path(p).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        files[p] = text
        todo.extend(os.path.normpath(os.path.join(os.path.dirname(p), m))
                    for m in IMPORT.findall(text))
    return files


def load_campaign(path: str, diags: Diagnostics, sources: SourceMap, *,
                  sweep: bool = False) -> Campaign | None:
    """Read and check a campaign file; None (with diagnostics) if it has errors.
    With ``sweep``, a continuous range without ``steps`` is one (a sweep
    cannot enumerate it; the falsifier searches it)."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as e:
        diags.error("C0001", f"cannot read the campaign: {e.strerror or e}", Span(path, 1, 1, 1, 2))
        return None
    except UnicodeDecodeError:
        diags.error("C0001", "the campaign is not valid UTF-8", Span(path, 1, 1, 1, 2))
        return None
    sources.add(path, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        line, col = (int(m.group(1)), int(m.group(2))) if m else (1, 1)
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        diags.error("C0001", f"not valid TOML: {msg}", Span(path, line, col, line, col + 1))
        return None
    r = _Reader(path, text, diags)
    r.known(data, (), TOP)
    head = r.table(data, "campaign")
    r.known(head, ("campaign",), CAMPAIGN_KEYS)
    name = head.get("name", Path(path).stem)
    if not isinstance(name, str):
        r.err("C0003", ("campaign", "name"), "`campaign.name` must be a string")
        name = Path(path).stem
    rel = head.get("scenario")
    if rel is None:
        r.err("C0002", ("campaign",), "missing key `campaign.scenario` (the base scenario's file)")
        return None
    if not isinstance(rel, str):
        r.err("C0003", ("campaign", "scenario"), "`campaign.scenario` must be a file name")
        return None
    scen = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), rel))
    try:
        scen_text = Path(scen).read_text(encoding="utf-8")
        base = tomllib.loads(scen_text)
    except OSError:
        r.err("C0005", ("campaign", "scenario"), f"no scenario file `{rel}` (looked for {scen})")
        return None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        r.err("C0005", ("campaign", "scenario"), f"the scenario `{rel}` cannot be read: {e}")
        return None
    fixed: dict[str, Any] = {}
    for k, v in flatten(r.table(data, "set")).items():
        k = ALIASES.get(k, k)
        try:
            set_value(apply(base, {}), k, v)
            fixed[k] = v
        except OverrideError as e:
            r.err("C0006", ("set", k.split(".")[0]), str(e))
    reqs: dict[str, str] = {}
    for k, v in r.table(data, "requirements").items():
        if not isinstance(v, str):
            r.err("C0003", ("requirements", k), f"`requirements.{k}` must be an STL formula "
                  "in a string")
            continue
        reqs[k] = v
    if reqs:   # the scenario's own requirements, with the campaign's added (or replaced)
        own = base.get("requirements", {})
        merged = {**(own if isinstance(own, dict) else {}), **reqs}
        fixed["requirements"] = merged
    axes = _axes(r, r.table(data, "axes"), ("axes",), apply(base, fixed))
    seen: set[str] = set()
    for a in axes:
        if a.name in seen:
            r.err("C0003", ("axes", a.name), f"axis `{a.name}` is given twice")
        seen.add(a.name)
    if sweep:
        for a in axes:
            if a.kind == "range" and not a.values:
                r.err("C0003", ("axes", a.name), f"axis `{a.name}` is a continuous range: give "
                      "`steps` (or `step`) to sweep it")
    fz = r.table(data, "falsify")
    r.known(fz, ("falsify",), FALSIFY_KEYS)
    falsify = Falsify()
    req = fz.get("requirement")
    if req is not None and not isinstance(req, str):
        r.err("C0003", ("falsify", "requirement"), "`falsify.requirement` must be a name")
    falsify.requirement = req if isinstance(req, str) else None
    # scipy's differential evolution needs a population of 5 at least
    for key, lo in (("budget", 5), ("population", 5), ("seed", 0)):
        v = fz.get(key)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            r.err("C0003", ("falsify", key), f"`falsify.{key}` must be an integer >= {lo}")
            continue
        setattr(falsify, key, v)
    if "axes" in fz:
        falsify.axes = _axes(r, r.table(fz, "axes", ("falsify",)), ("falsify", "axes"),
                             apply(base, fixed))
    if diags.has_errors:
        return None
    files = {scen: scen_text, **_bundle(scen, apply(base, fixed))}
    for ov in _spec_overrides(axes + (falsify.axes or [])):   # an axis of protocols
        files.update(_bundle(scen, apply(base, {**fixed, **ov})))
    h = hashlib.sha256(__version__.encode())
    for p in sorted(files):
        h.update(p.encode() + b"\0" + files[p].encode() + b"\0")
    return Campaign(path, name, scen, base, fixed, axes, reqs, falsify, files, h.hexdigest())

