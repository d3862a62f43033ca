"""Scenarios as TOML files (read with ``tomllib``), checked before anything runs.

Every problem is a diagnostic ``path:line:col: error[S0xxx]: message`` that
names the key and the reason (codes in ``docs/simulator.md`` and
``docs/diagnostics.md``).  :func:`load_scenario` collects them all and returns
None if any is an error.  The format is documented in ``docs/simulator.md``
("Scenarios"); the shipped ones are ``examples/platoon/*.toml``.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from picc.can.secoc import Security, key_for_group
from picc.diagnostics import Diagnostics, SourceMap, Span
from picc.sim.attacks import KINDS as ATTACK_KINDS
from picc.sim.attacks import Attack
from picc.sim.cars import CATALOGUE, NUMERIC_FIELDS, REQUIRED_FIELDS, Car, lookup
from picc.sim.laws import LAWS
from picc.sim.laws.cruise import Profile
from picc.sim.road import Road, Section
from picc.sim.tomlpos import Path, key_positions, locate

AXES = ("g_x", "f_x", "g_y", "f_y", "h_y")
DEFAULT_LAWS = {"g_x": "cruise", "f_x": "pid", "g_y": "lane", "f_y": "lane", "h_y": "lane"}
PROFILE_KINDS = ("constant", "brake", "sine")
MAX_PER_GROUP = 254
# The ranges of every scenario number (docs/simulator.md, "Ranges"): a value
# outside is S0003 naming the key, the range and the value.  They keep a run
# bounded (steps, vehicles, lanes drawn) and physically meaningful.
MAX_DURATION_S = 86_400.0           # a day of simulated time
MIN_PLANT_DT_S, MAX_PLANT_DT_S = 1e-4, 0.1
MAX_STEPS = 10_000_000              # duration_s / plant_dt_s
MAX_PERIOD_S = 10.0
MAX_LANES = 16
MAX_LANE_WIDTH_M = 10.0
MAX_SECTION_M = 1e6
MAX_CURVATURE_1_M = 0.5             # a radius of 2 m
MAX_RANGE_M = 100_000.0
MAX_LASER_M = 1000.0
BITRATE_RANGE = (10_000, 1_000_000)  # classic CAN
MAX_FAULT_DELAY_S = 10.0
MAX_FLOOR_M = 100.0
MAX_SEED = 2**63 - 1
MAX_SPEED_M_S = 100.0               # 360 km/h
MAX_POSITION_M = 1e6
MAX_OFFSET_M = 1000.0
MAX_GROUP = 4095                    # buses (V2V cells): a fleet of 5,000 has 500
MAX_ADDRESS = 253
MAX_VEHICLES = 10_000
MAX_SPACING_M = 1000.0
MAX_CAR_FIGURE = 1e6
MAX_PARAM = 1e6
MAX_DECEL_M_S2 = 20.0
MAX_FREQ_HZ = 10.0
FAULT_KINDS = ("loss", "delay", "duplicate", "corrupt")
EVENT_KINDS = ("silent", "resume", "leave")


@dataclass(frozen=True)
class ScenarioEvent:
    """``[[events]]``: at ``t_s`` the radio of vehicle ``vehicle`` (its index)
    stops (``silent``: it sends and receives no π message and no beacon, and
    keeps driving on its laws) or starts again (``resume``), or the vehicle's
    exit is where it is then (``leave``: its ``exit_dist`` reads 0)."""

    t_s: float
    vehicle: int
    kind: str


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of a scenario, resolved."""

    name: str
    car: Car
    role: str
    lane: int
    s_m: float
    d_m: float
    speed_m_s: float
    laws: dict[str, str]
    params: dict[str, float]
    leader: str | None
    profile: Profile
    target_lane: int | None
    group: int
    address: int


@dataclass(frozen=True)
class SecuritySpec:
    """``[can] security``: SecOC-style authenticated frames (docs/security.md)."""

    secret: bytes                          # each group's key is derived from it
    keys: dict[int, bytes]                 # or given per group
    mac_bytes: int = 4
    fv_bytes: int = 2
    window_s: float = 1.0

    def for_group(self, group: int) -> Security:
        key = self.keys.get(group) or key_for_group(self.secret, group)
        return Security(key, self.mac_bytes, self.fv_bytes, self.window_s)


@dataclass
class Scenario:
    """A checked scenario, ready for :func:`picc.sim.loop.run`."""

    path: str
    name: str
    spec_path: str
    duration_s: float
    seed: int
    road: Road
    vehicles: list[VehicleSpec]
    plant_dt_s: float = 0.01
    control_period_s: float = 0.1
    mpc_period_s: float = 0.1
    radio_range_m: float = 300.0
    beacon_period_s: float = 0.01
    beacon_loss: float = 0.0
    laser_range_m: float = 100.0
    bitrate: int = 500_000
    faults: list[dict[str, Any]] = field(default_factory=list)
    floor_m: float = 2.0
    transport: str = "can"
    law_period_s: float = 0.05
    security: SecuritySpec | None = None
    attacks: list[Attack] = field(default_factory=list)
    plant: str = "bicycle"                  # or "sumo" (picc.sim.sumo)
    sumo: dict[str, Any] = field(default_factory=dict)    # the [sumo] table, checked
    events: list[ScenarioEvent] = field(default_factory=list)
    requirements: dict[str, str] = field(default_factory=dict)

    def by_name(self) -> dict[str, int]:
        return {v.name: i for i, v in enumerate(self.vehicles)}


# ----------------------------------------------------------------- checking

class _Checker:
    def __init__(self, path: str, text: str, diags: Diagnostics) -> None:
        self.path = path
        self.diags = diags
        self.pos = key_positions(text)

    def span(self, where: Path) -> Span:
        line, col, n = locate(self.pos, where)
        return Span(self.path, line, col, line, col + max(n, 1))

    def err(self, code: str, where: Path, message: str) -> None:
        self.diags.error(code, message, self.span(where))

    def table(self, data: dict[str, Any], where: Path, known: tuple[str, ...]) -> None:
        for k in data:
            if k not in known:
                self.err("S0004", (*where, k),
                         f"unknown key `{_dotted((*where, k))}` (known here: {', '.join(known)})")

    def num(self, data: dict[str, Any], key: str, where: Path, default: float | None, *,
            lo: float | None = None, hi: float | None = None, strict_lo: bool = False,
            unit: str = "") -> float:
        if key not in data:
            if default is None:
                self.err("S0002", where, f"missing key `{_dotted((*where, key))}`"
                         + (f" (a number in {unit})" if unit else ""))
                return math.nan
            return default
        v = data[key]
        at = (*where, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err("S0003", at, f"`{_dotted(at)}` must be a number"
                     + (f" in {unit}" if unit else "") + f", not {_toml_type(v)}")
            return math.nan
        v = float(v)
        if not math.isfinite(v):
            self.err("S0003", at, f"`{_dotted(at)}` must be finite")
            return math.nan
        if lo is not None and (v <= lo if strict_lo else v < lo) or hi is not None and v > hi:
            low = f"{'>' if strict_lo else '>='} {lo:g}" if lo is not None else ""
            high = f"<= {hi:g}" if hi is not None else ""
            want = f"{low} and {high}" if low and high else low or high
            self.err("S0003", at, f"`{_dotted(at)}` must be {want}" + (f" {unit}" if unit else "")
                     + f" (got {v:g})")
            return math.nan
        return v

    def integer(self, data: dict[str, Any], key: str, where: Path, default: int | None, *,
                lo: int | None = None, hi: int | None = None) -> int:
        if key not in data:
            if default is None:
                self.err("S0002", where, f"missing key `{_dotted((*where, key))}` (an integer)")
                return 0
            return default
        v = data[key]
        at = (*where, key)
        if isinstance(v, bool) or not isinstance(v, int):
            self.err("S0003", at, f"`{_dotted(at)}` must be an integer, not {_toml_type(v)}")
            return 0
        if lo is not None and v < lo or hi is not None and v > hi:
            shown = str(v) if abs(v) < 10**15 else f"{v:.3e}"
            want = f"between {lo} and {hi}" if lo is not None and hi is not None else \
                f">= {lo}" if lo is not None else f"<= {hi}"
            self.err("S0003", at, f"`{_dotted(at)}` must be {want} (got {shown})")
            return default if default is not None and (lo is None or default >= lo) else \
                (lo if lo is not None else 0)
        return v

    def string(self, data: dict[str, Any], key: str, where: Path, default: str | None) -> str:
        if key not in data:
            if default is None:
                self.err("S0002", where, f"missing key `{_dotted((*where, key))}` (a string)")
                return ""
            return default
        v = data[key]
        if not isinstance(v, str):
            self.err("S0003", (*where, key), f"`{_dotted((*where, key))}` must be a string, "
                     f"not {_toml_type(v)}")
            return ""
        return v

    def sub(self, data: dict[str, Any], key: str, where: Path) -> dict[str, Any]:
        v = data.get(key, {})
        if not isinstance(v, dict):
            self.err("S0003", (*where, key), f"`{_dotted((*where, key))}` must be a table, "
                     f"not {_toml_type(v)}")
            return {}
        return v


def _dotted(path: Path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (("." if out else "") + str(p))
    return out


def _toml_type(v: object) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


TOP = ("scenario", "road", "timing", "radio", "sensors", "can", "safety", "cars",
       "defaults", "vehicles", "platoons", "sumo", "events", "requirements")
PLANTS = ("bicycle", "sumo")
VEHICLE_KEYS = ("name", "car", "role", "lane", "s_m", "d_m", "speed_m_s", "laws", "params",
                "leader", "speed_profile", "target_lane", "group", "address")
PLATOON_KEYS = ("name", "car", "cars", "lane", "s_m", "speed_m_s", "size", "spacing_m",
                "joiners", "joiner_lane", "joiner_ahead_m", "joiner_cars", "laws",
                "joiner_laws", "params", "group")


# the spec's roles, each role's parameters and (optionally) its largest V2V
# payload in bytes, what authenticated frames grow
SpecInfo = Callable[[str], ("tuple[tuple[str, ...], dict[str, tuple[str, ...]]] "
                            "| tuple[tuple[str, ...], dict[str, tuple[str, ...]], int] | None")]


def load_scenario(path: str, diags: Diagnostics, sources: SourceMap,
                  spec_info: SpecInfo | None = None) -> Scenario | None:
    """Read and check a scenario.  ``spec_info(spec_path)`` gives the spec's
    roles and each role's automaton parameters (None if the spec does not
    compile); with it, vehicles' roles and parameter overrides are checked."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        diags.error("S0001", f"cannot read the scenario: {e.strerror or e}", Span(path, 1, 1, 1, 2))
        return None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        diags.error("S0001", "the scenario is not valid UTF-8", Span(path, 1, 1, 1, 2))
        return None
    sources.add(path, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(e))
        line, col = (int(m.group(1)), int(m.group(2))) if m else (1, 1)
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(e))
        diags.error("S0001", f"not valid TOML: {msg}", Span(path, line, col, line, col + 1))
        return None
    c = _Checker(path, text, diags)
    c.table(data, (), TOP)
    sc = c.sub(data, "scenario", ())
    c.table(sc, ("scenario",), ("name", "spec", "duration_s", "seed", "transport", "plant"))
    name = c.string(sc, "name", ("scenario",), os.path.splitext(os.path.basename(path))[0])
    spec_rel = c.string(sc, "spec", ("scenario",), None)
    if "spec" in sc and isinstance(sc["spec"], str) and not spec_rel.strip():
        c.err("S0003", ("scenario", "spec"), "`scenario.spec` is empty: it names the .pi file "
              "of the controllers, relative to the scenario")
        spec_rel = ""
    spec_path = os.path.normpath(os.path.join(os.path.dirname(path), spec_rel)) if spec_rel else ""
    if spec_rel and not os.path.isfile(spec_path):
        c.err("S0005", ("scenario", "spec"), f"no spec file `{spec_rel}` (looked for {spec_path})")
    duration = c.num(sc, "duration_s", ("scenario",), None, lo=0, strict_lo=True,
                     hi=MAX_DURATION_S, unit="s")
    seed = c.integer(sc, "seed", ("scenario",), 0, lo=0, hi=MAX_SEED)
    transport = c.string(sc, "transport", ("scenario",), "can")
    if transport not in ("can", "memory"):
        c.err("S0003", ("scenario", "transport"), "`scenario.transport` must be \"can\" or \"memory\"")
    plant_name = c.string(sc, "plant", ("scenario",), "bicycle")
    if plant_name not in PLANTS:
        c.err("S0003", ("scenario", "plant"), "`scenario.plant` must be \"bicycle\" (the bundled "
              "model) or \"sumo\"")
    elif plant_name == "sumo":
        from picc.sim.sumo import available
        why = available()
        if why is not None:
            c.err("S0031", ("scenario", "plant"), why)
    su = c.sub(data, "sumo", ())
    c.table(su, ("sumo",), ("lane_change_s",))
    sumo_opts = {"lane_change_s": c.num(su, "lane_change_s", ("sumo",), 5.0, lo=0,
                                        strict_lo=True, hi=60.0, unit="s")}

    rd = c.sub(data, "road", ())
    c.table(rd, ("road",), ("lanes", "lane_width_m", "sections"))
    lanes = c.integer(rd, "lanes", ("road",), 2, lo=1, hi=MAX_LANES)
    lane_w = c.num(rd, "lane_width_m", ("road",), 3.5, lo=0, strict_lo=True, hi=MAX_LANE_WIDTH_M,
                   unit="m")
    sections: list[Section] = []
    secs = rd.get("sections", [])
    if not isinstance(secs, list):
        c.err("S0003", ("road", "sections"), "`road.sections` must be an array of tables")
        secs = []
    for k, s in enumerate(secs):
        where: Path = ("road", "sections")
        if not isinstance(s, dict):
            c.err("S0003", where, f"`road.sections[{k}]` must be a table "
                  "{ length_m = ..., curvature_1_m = ... }")
            continue
        c.table(s, where, ("length_m", "curvature_1_m"))
        sections.append(Section(c.num(s, "length_m", where, None, lo=0, strict_lo=True,
                                      hi=MAX_SECTION_M, unit="m"),
                                c.num(s, "curvature_1_m", where, 0.0, lo=-MAX_CURVATURE_1_M,
                                      hi=MAX_CURVATURE_1_M, unit="1/m")))
    if not all(math.isfinite(x.length_m) and math.isfinite(x.curvature_1_m) for x in sections):
        sections = []
    road = Road(lanes, lane_w, tuple(sections)) if math.isfinite(lane_w) else Road(lanes)

    tm = c.sub(data, "timing", ())
    c.table(tm, ("timing",), ("plant_dt_s", "control_period_s", "law_period_s",
                              "mpc_period_s"))
    plant_dt = c.num(tm, "plant_dt_s", ("timing",), 0.01, lo=MIN_PLANT_DT_S, hi=MAX_PLANT_DT_S,
                     unit="s")
    if math.isfinite(duration) and math.isfinite(plant_dt) and duration / plant_dt > MAX_STEPS:
        c.err("S0003", ("scenario", "duration_s"), f"`scenario.duration_s` = {duration:g} s at "
              f"`timing.plant_dt_s` = {plant_dt:g} s is {duration / plant_dt:.3g} plant steps; "
              f"a run takes at most {MAX_STEPS:.0e} (a longer step, or a shorter run)")
    periods = {}
    whole = True
    for key, default in (("control_period_s", 0.1), ("law_period_s", 0.05),
                         ("mpc_period_s", 0.1)):
        p = c.num(tm, key, ("timing",), default, lo=0, strict_lo=True, hi=MAX_PERIOD_S, unit="s")
        if math.isfinite(p) and math.isfinite(plant_dt) and p > 0 and plant_dt > 0:
            ratio = p / plant_dt
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                whole = False
                c.err("S0003", ("timing", key), f"`timing.{key}` ({p:g} s) must be a whole "
                      f"multiple of `timing.plant_dt_s` ({plant_dt:g} s)")
        periods[key] = p
    law_p, ctl_p = periods["law_period_s"], periods["control_period_s"]
    if whole and all(math.isfinite(x) and x > 0 for x in (law_p, ctl_p, plant_dt)):
        ratio = ctl_p / law_p
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            c.err("S0003", ("timing", "control_period_s"), f"`timing.control_period_s` "
                  f"({ctl_p:g} s) must be a whole multiple of `timing.law_period_s` ({law_p:g} s)")
    ra = c.sub(data, "radio", ())
    c.table(ra, ("radio",), ("range_m", "beacon_period_s", "beacon_loss"))
    radio = c.num(ra, "range_m", ("radio",), 300.0, lo=0, strict_lo=True, hi=MAX_RANGE_M, unit="m")
    beacon_p = c.num(ra, "beacon_period_s", ("radio",), 0.01, lo=0, strict_lo=True,
                     hi=MAX_PERIOD_S, unit="s")
    beacon_loss = c.num(ra, "beacon_loss", ("radio",), 0.0, lo=0, hi=1)
    se = c.sub(data, "sensors", ())
    c.table(se, ("sensors",), ("laser_range_m",))
    laser = c.num(se, "laser_range_m", ("sensors",), 100.0, lo=0, strict_lo=True, hi=MAX_LASER_M,
                  unit="m")
    cn = c.sub(data, "can", ())
    c.table(cn, ("can",), ("bitrate", "faults", "security", "attacks"))
    bitrate = c.integer(cn, "bitrate", ("can",), 500_000, lo=BITRATE_RANGE[0], hi=BITRATE_RANGE[1])
    faults = cn.get("faults", [])
    if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
        c.err("S0003", ("can", "faults"), "`can.faults` must be an array of tables")
        faults = []
    for f in faults:
        where_f: Path = ("can", "faults")
        c.table(f, where_f, ("kind", "probability", "delay_s"))
        kind = c.string(f, "kind", where_f, None)
        if kind and kind not in FAULT_KINDS:
            c.err("S0003", (*where_f, "kind"), f"unknown fault `{kind}` (known: "
                  f"{', '.join(FAULT_KINDS)})")
        c.num(f, "probability", where_f, None, lo=0, hi=1)
        c.num(f, "delay_s", where_f, 0.01, lo=0, hi=MAX_FAULT_DELAY_S, unit="s")
    security = _security(c, cn, seed)
    attacks = _attacks(c, cn)
    sf = c.sub(data, "safety", ())
    c.table(sf, ("safety",), ("floor_m",))
    floor = c.num(sf, "floor_m", ("safety",), 2.0, lo=0, hi=MAX_FLOOR_M, unit="m")

    cars = _cars(c, c.sub(data, "cars", ()))
    defaults = c.sub(data, "defaults", ())
    c.table(defaults, ("defaults",), ("car", "laws", "params", "speed_m_s"))
    # checked once here: a bad default is one error, not one per vehicle
    defaults = dict(defaults)
    if "speed_m_s" in defaults:
        defaults["speed_m_s"] = c.num(defaults, "speed_m_s", ("defaults",), None, lo=0,
                                      hi=MAX_SPEED_M_S, unit="m/s")
    if "car" in defaults and not isinstance(defaults["car"], str):
        c.string(defaults, "car", ("defaults",), None)
        defaults["car"] = None
    if "params" in defaults:
        defaults["params"] = _params(c, defaults["params"], ("defaults", "params"), {})
    if "laws" in defaults:
        defaults["laws"] = _laws(c, defaults["laws"], ("defaults", "laws"), DEFAULT_LAWS)

    vehicles: list[VehicleSpec] = []
    where_of: list[Path] = []
    raw_vs = data.get("vehicles", [])
    if not isinstance(raw_vs, list):
        c.err("S0003", ("vehicles",), "`vehicles` must be an array of tables ([[vehicles]])")
        raw_vs = []
    for k, v in enumerate(raw_vs):
        vs = _vehicle(c, v, ("vehicles", k), defaults, cars, road, f"v{k + 1}")
        if vs is not None:
            vehicles.append(vs)
            where_of.append(("vehicles", k))
    raw_ps = data.get("platoons", [])
    if not isinstance(raw_ps, list):
        c.err("S0003", ("platoons",), "`platoons` must be an array of tables ([[platoons]])")
        raw_ps = []
    for k, p in enumerate(raw_ps):
        for vs in _platoon(c, p, ("platoons", k), defaults, cars, road, k):
            vehicles.append(vs)
            where_of.append(("platoons", k))
    if len(vehicles) > MAX_VEHICLES:
        c.err("S0018", (), f"the scenario has {len(vehicles)} vehicles; picc simulates at most "
              f"{MAX_VEHICLES}")
        vehicles, where_of = vehicles[:MAX_VEHICLES], where_of[:MAX_VEHICLES]
    if not vehicles and not diags.has_errors:
        c.err("S0002", (), "the scenario has no vehicles (add [[vehicles]] or [[platoons]] tables)")
    roles = role_params = None
    if spec_info is not None and spec_path and os.path.isfile(spec_path):
        info = spec_info(spec_path)
        if info is None:
            c.err("S0006", ("scenario", "spec"), f"the spec `{spec_rel}` has errors (above)")
        else:
            roles, role_params = info[0], info[1]
            if security is not None and len(info) > 2:
                _fits_secured(c, cn, security, info[2])  # type: ignore[misc]
    _cross_checks(c, vehicles, where_of, road, roles, role_params)
    for k, why in plant_problems(vehicles, road, plant_name):
        at = where_of[k]
        c.err("S0003", (*at, "d_m") if at[0] == "vehicles" else at, why)
    events = _events(c, data.get("events", []), vehicles, duration)
    requirements = _requirements(c, c.sub(data, "requirements", ()), vehicles, ctl_p)
    if diags.has_errors:
        return None
    return Scenario(path, name, spec_path, duration, seed, road, _addressed(vehicles),
                    plant_dt, periods["control_period_s"], periods["mpc_period_s"], radio,
                    beacon_p, beacon_loss, laser, bitrate, list(faults), floor, transport,
                    periods["law_period_s"], plant=plant_name, sumo=sumo_opts, events=events,
                    requirements=requirements, security=security, attacks=attacks)


def _events(c: _Checker, raw: object, vehicles: list[VehicleSpec],
            duration: float) -> list[ScenarioEvent]:
    """``[[events]]``: ``{ t_s, vehicle, kind = "silent" | "resume" | "leave", duration_s }``;
    a ``silent`` event with ``duration_s`` resumes by itself after that long."""
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        c.err("S0003", ("events",), "`events` must be an array of tables ([[events]])")
        return []
    names = {v.name: i for i, v in enumerate(vehicles)}
    out: list[ScenarioEvent] = []
    for k, e in enumerate(raw):
        where: Path = ("events", k)
        c.table(e, where, ("t_s", "vehicle", "kind", "duration_s"))
        t = c.num(e, "t_s", where, None, lo=0, hi=MAX_DURATION_S, unit="s")
        if math.isfinite(duration) and math.isfinite(t) and t > duration:
            c.err("S0003", (*where, "t_s"), f"`t_s` ({t:g} s) is after the end of the run "
                  f"(`scenario.duration_s` = {duration:g} s)")
        who = c.string(e, "vehicle", where, None)
        kind = c.string(e, "kind", where, None)
        if kind and kind not in EVENT_KINDS:
            c.err("S0003", (*where, "kind"), f"unknown event `{kind}` (known: "
                  f"{', '.join(EVENT_KINDS)})")
        if who and who not in names and vehicles:
            c.err("S0016", (*where, "vehicle"), f"no vehicle named `{who}` (vehicles: "
                  f"{', '.join(sorted(names))})")
        span = c.num(e, "duration_s", where, math.inf, lo=0, strict_lo=True, unit="s")
        if "duration_s" in e and kind != "silent":
            c.err("S0003", (*where, "duration_s"), "`duration_s` goes with kind = \"silent\" "
                  "(how long the radio stays off)")
        if who in names and kind in EVENT_KINDS and math.isfinite(t):
            out.append(ScenarioEvent(t, names[who], kind))
            if kind == "silent" and math.isfinite(span):
                out.append(ScenarioEvent(t + span, names[who], "resume"))
    out.sort(key=lambda ev: ev.t_s)         # stable: same-time events keep their order
    return out


def _requirements(c: _Checker, table: dict[str, Any], vehicles: list[VehicleSpec],
                  period_s: float) -> dict[str, str]:
    """``[requirements]``: name = "STL formula" over the trace's signals (S0030)."""
    out: dict[str, str] = {}
    if not table:
        return out
    from picc.campaign.stl import check
    names = [v.name for v in vehicles]
    period = period_s if math.isfinite(period_s) and period_s > 0 else 0.1
    vehicles_ok = not c.diags.has_errors      # else a vehicle's signals may be missing
    for key, formula in table.items():
        at = ("requirements", key)
        if not isinstance(formula, str):
            c.err("S0003", at, f"`requirements.{key}` must be an STL formula in a string, "
                  f"not {_toml_type(formula)}")
            continue
        why = check(formula, names, period)
        if why is not None and (vehicles_ok or not why.startswith("unknown signal")):
            c.err("S0030", at, f"requirement `{key}`: {why}")
            continue
        out[key] = formula
    return out


SECURITY_KEYS = ("scheme", "secret", "keys", "mac_bytes", "freshness_bytes", "window_s")


def _security(c: _Checker, cn: dict[str, Any], seed: int) -> SecuritySpec | None:
    """``[can] security = "hmac-sha256"`` (keys derived from the seed: a
    simulation's stand-in for key distribution) or ``"off"``, or a table."""
    raw = cn.get("security", "off")
    where: Path = ("can", "security")
    if isinstance(raw, str):
        raw = {"scheme": raw}
    if not isinstance(raw, dict):
        c.err("S0003", where, "`can.security` must be \"hmac-sha256\", \"off\" or a table")
        return None
    c.table(raw, where, SECURITY_KEYS)
    scheme = c.string(raw, "scheme", where, "hmac-sha256")
    if scheme not in ("hmac-sha256", "off"):
        c.err("S0003", (*where, "scheme") if "scheme" in cn.get("security", {}) else where,
              f"unknown security scheme `{scheme}` (known: hmac-sha256, off)")
        return None
    if scheme == "off":
        return None
    secret = seed.to_bytes(8, "big") + b"picc scenario secret"
    keys: dict[int, bytes] = {}
    for key, text in (("secret", raw.get("secret")),):
        if text is not None:
            b = _hex(c, text, (*where, key))
            if b is not None:
                secret = b
    kt = raw.get("keys", {})
    if not isinstance(kt, dict):
        c.err("S0003", (*where, "keys"), "`can.security.keys` must be a table "
              "{ 0 = \"hex key\", ... } by group")
        kt = {}
    for g, text in kt.items():
        if not str(g).isdigit() or int(g) > MAX_GROUP:
            c.err("S0003", (*where, "keys", g), f"`{g}` is not a group number (0 to {MAX_GROUP})")
            continue
        b = _hex(c, text, (*where, "keys", g))
        if b is not None:
            keys[int(g)] = b
    mac = c.integer(raw, "mac_bytes", where, 4, lo=3, hi=16)
    fv = c.integer(raw, "freshness_bytes", where, 2, lo=1, hi=4)
    cycle = (1 << (8 * fv)) / 16384 if 1 <= fv <= 4 else 4.0
    window = c.num(raw, "window_s", where, 1.0, lo=0, strict_lo=True, hi=cycle / 2 * 0.999,
                   unit="s")
    return SecuritySpec(secret, keys, mac, fv, window)


def _fits_secured(c: _Checker, cn: dict[str, Any], security: SecuritySpec,
                  largest: int) -> None:
    """Authenticated frames carry the PDU, the freshness and the MAC in one CAN
    FD frame: the spec's largest V2V payload must leave room for them."""
    need = largest + security.fv_bytes + security.mac_bytes
    if need <= 64:
        return
    raw = cn.get("security")
    where: Path = ("can", "security")
    if isinstance(raw, dict) and "mac_bytes" in raw:
        where = (*where, "mac_bytes")
    room = 64 - largest
    fix = f"at most {room} bytes of freshness and MAC together" if room >= 4 else \
        "no room even for the smallest trailer (1 freshness and 3 MAC bytes)"
    c.err("S0003", where, f"with {security.fv_bytes} freshness and {security.mac_bytes} MAC "
          f"bytes, the spec's largest V2V frame ({largest} bytes) needs {need}, more than a "
          f"CAN FD frame's 64: {fix}")


def _hex(c: _Checker, text: object, where: Path) -> bytes | None:
    if not isinstance(text, str):
        c.err("S0003", where, f"`{_dotted(where)}` must be a string of hex digits")
        return None
    try:
        b = bytes.fromhex(text)
    except ValueError:
        c.err("S0003", where, f"`{_dotted(where)}` is not hex digits")
        return None
    if len(b) < 16:
        c.err("S0003", where, f"`{_dotted(where)}` has {len(b)} bytes; a key has at least 16")
        return None
    return b


ATTACK_KEYS = ("kind", "group", "start_s", "stop_s", "rate_hz", "delay_s", "count")


def _attacks(c: _Checker, cn: dict[str, Any]) -> list[Attack]:
    raw = cn.get("attacks", [])
    if not isinstance(raw, list) or not all(isinstance(a, dict) for a in raw):
        c.err("S0003", ("can", "attacks"), "`can.attacks` must be an array of tables "
              "([[can.attacks]])")
        return []
    out = []
    for a in raw:
        where: Path = ("can", "attacks")
        c.table(a, where, ATTACK_KEYS)
        kind = c.string(a, "kind", where, None)
        if kind and kind not in ATTACK_KINDS:
            c.err("S0003", (*where, "kind"), f"unknown attack `{kind}` (known: "
                  f"{', '.join(ATTACK_KINDS)})")
            continue
        start = c.num(a, "start_s", where, 0.0, lo=0, hi=MAX_DURATION_S, unit="s")
        stop = c.num(a, "stop_s", where, MAX_DURATION_S, lo=0, hi=MAX_DURATION_S, unit="s")
        out.append(Attack(kind, c.integer(a, "group", where, 0, lo=0, hi=MAX_GROUP), start, stop,
                          c.num(a, "rate_hz", where, 500.0, lo=0, strict_lo=True, hi=10_000,
                                unit="Hz"),
                          c.num(a, "delay_s", where, 10.0, lo=0, hi=MAX_DURATION_S, unit="s"),
                          c.integer(a, "count", where, 16, lo=1, hi=64)))
    return out


def plant_problems(vehicles: list[VehicleSpec], road: Road, plant: str) -> list[tuple[int, str]]:
    """What the plant cannot do with these vehicles: (index, why) each.  SUMO
    puts a vehicle on its lane's centre, so a start offset from it cannot map."""
    out = []
    if plant == "sumo":
        for k, v in enumerate(vehicles):
            off = v.d_m - float(road.lane_centre(v.lane))
            if abs(off) > 1e-9:
                out.append((k, (f"`{v.name}` starts {off:+g} m off its lane's centre "
                                "(`d_m`): the SUMO plant places vehicles on lane centres "
                                "(drop `d_m`, or use the bundled plant)")))
    return out


def _cars(c: _Checker, table: dict[str, Any]) -> dict[str, Car]:
    out: dict[str, Car] = {}
    for name, body in table.items():
        where: Path = ("cars", name)
        if not isinstance(body, dict):
            c.err("S0003", where, f"`cars.{name}` must be a table of the car's figures")
            continue
        c.table(body, where, ("base", *NUMERIC_FIELDS))
        base_name = body.get("base")
        values: dict[str, float] = {}
        base = None
        if base_name is not None:
            base = lookup(str(base_name), out)
            if base is None:
                c.err("S0010", (*where, "base"), f"unknown car `{base_name}` "
                      f"(known: prius, x5, czero{', ' + ', '.join(out) if out else ''})")
                continue
        for f in NUMERIC_FIELDS:
            if f in body or base is None and f in REQUIRED_FIELDS:
                values[f] = c.num(body, f, where, None, lo=0, strict_lo=True, hi=MAX_CAR_FIGURE)
        if base is not None:
            from picc.sim.cars import derive
            out[name.lower()] = derive(base, name.lower(), **values)
        elif all(math.isfinite(x) for x in values.values()):
            out[name.lower()] = Car(name.lower(), **values)   # type: ignore[arg-type]
    return out


def _laws(c: _Checker, raw: object, where: Path, base: dict[str, str]) -> dict[str, str]:
    laws = dict(base)
    if raw is None:
        return laws
    if not isinstance(raw, dict):
        c.err("S0003", where, f"`{_dotted(where)}` must be a table such as "
              "{ f_x = \"pid\" }")
        return laws
    for axis, law in raw.items():
        at = (*where, axis)
        if axis not in AXES:
            c.err("S0011", at, f"`{axis}` is not a law the automata name ({', '.join(AXES)})")
            continue
        if not isinstance(law, str):
            c.err("S0003", at, f"`{_dotted(at)}` must be a string naming a law")
            continue
        impl = LAWS.get(law)
        if impl is None:
            c.err("S0011", at, f"unknown law `{law}` for {axis} (known: "
                  f"{', '.join(k for k, v in LAWS.items() if axis in v.serves)})")
        elif axis not in impl.serves:
            c.err("S0011", at, f"law `{law}` cannot drive {axis} (it serves "
                  f"{', '.join(impl.serves)})")
        else:
            laws[axis] = law
    return laws


def _params(c: _Checker, raw: object, where: Path, base: dict[str, float]) -> dict[str, float]:
    out = dict(base)
    if raw is None:
        return out
    if not isinstance(raw, dict):
        c.err("S0003", where, f"`{_dotted(where)}` must be a table such as {{ d_x = 10.0 }}")
        return out
    for k in raw:
        if k in POSITIVE_PARAMS:
            v = c.num(raw, k, where, None, lo=0, strict_lo=True, hi=POSITIVE_PARAMS[k][0],
                      unit=POSITIVE_PARAMS[k][1])
        else:
            v = c.num(raw, k, where, None, lo=-MAX_PARAM, hi=MAX_PARAM,
                      unit="the parameter's unit")
        if math.isfinite(v):
            out[k] = v
    return out


# parameters the simulator itself reads, with their ranges: d_x is the gap the
# followers' law keeps (0 or less would mean driving into the car ahead)
POSITIVE_PARAMS = {"d_x": (MAX_SPACING_M, "m")}


def _profile(c: _Checker, raw: object, where: Path, speed: float) -> Profile:
    if raw is None:
        return Profile(speed)
    if not isinstance(raw, dict):
        c.err("S0003", where, f"`{_dotted(where)}` must be a table such as "
              "{ kind = \"brake\", t0_s = 5, decel_m_s2 = 8 }")
        return Profile(speed)
    c.table(raw, where, ("kind", "t0_s", "decel_m_s2", "to_m_s", "amp_m_s", "freq_hz"))
    kind = c.string(raw, "kind", where, "constant")
    if kind not in PROFILE_KINDS:
        c.err("S0019", (*where, "kind"), f"unknown speed profile `{kind}` "
              f"(known: {', '.join(PROFILE_KINDS)})")
    return Profile(speed, kind, c.num(raw, "t0_s", where, 0.0, lo=0, hi=MAX_DURATION_S, unit="s"),
                   c.num(raw, "decel_m_s2", where, 8.0, lo=0, strict_lo=True, hi=MAX_DECEL_M_S2,
                         unit="m/s²"),
                   c.num(raw, "to_m_s", where, 0.0, lo=0, hi=MAX_SPEED_M_S, unit="m/s"),
                   c.num(raw, "amp_m_s", where, 10 / 3.6, lo=0, hi=MAX_SPEED_M_S, unit="m/s"),
                   c.num(raw, "freq_hz", where, 0.2, lo=0, strict_lo=True, hi=MAX_FREQ_HZ,
                         unit="Hz"))


def _car(c: _Checker, name: str, at: Path, cars: dict[str, Car]) -> Car | None:
    car = lookup(name, cars)
    if car is None:
        c.err("S0010", at, f"unknown car `{name}` (known: prius, x5, czero"
              + (", " + ", ".join(cars) if cars else "") + "; add others under [cars])")
    return car


def _vehicle(c: _Checker, v: object, where: Path, defaults: dict[str, Any],
             cars: dict[str, Car], road: Road, fallback: str) -> VehicleSpec | None:
    if not isinstance(v, dict):
        c.err("S0003", where, "each [[vehicles]] entry must be a table")
        return None
    c.table(v, where, VEHICLE_KEYS)
    name = c.string(v, "name", where, fallback)
    dcar = defaults.get("car")
    if "car" in v:
        car_name = c.string(v, "car", where, None)
    elif "car" in defaults:             # (a bad default was reported once, above)
        car_name = dcar if isinstance(dcar, str) else ""
    else:       # a vehicle without a car was dropped in silence: "the scenario has no vehicles"
        c.err("S0002", where, f"missing key `{_dotted((*where, 'car'))}` (a car: "
              f"{', '.join(CATALOGUE)} or one of [cars]; or give every vehicle one in "
              "[defaults])")
        car_name = ""
    car = _car(c, car_name, (*where, "car") if "car" in v else where, cars) if car_name else None
    role = c.string(v, "role", where, None)
    lane = c.integer(v, "lane", where, 0, lo=0, hi=MAX_LANES - 1)
    if lane >= road.lanes:
        c.err("S0017", (*where, "lane"), f"lane {lane} is not on the road (it has {road.lanes} "
              f"lane{'s' if road.lanes != 1 else ''}, 0 to {road.lanes - 1})")
    s = c.num(v, "s_m", where, None, lo=-MAX_POSITION_M, hi=MAX_POSITION_M, unit="m")
    d_default = float(road.lane_centre(min(lane, road.lanes - 1)))
    d = c.num(v, "d_m", where, d_default, lo=-MAX_OFFSET_M, hi=MAX_OFFSET_M, unit="m")
    if "speed_m_s" in v or "speed_m_s" not in defaults:
        speed = c.num(v, "speed_m_s", where, None, lo=0, hi=MAX_SPEED_M_S, unit="m/s")
    else:
        speed = defaults["speed_m_s"]      # nan if it was wrong (reported once, above)
    laws = _laws(c, v.get("laws"), (*where, "laws"), defaults.get("laws", DEFAULT_LAWS))
    params = _params(c, v.get("params"), (*where, "params"), defaults.get("params", {}))
    leader = v.get("leader")
    if leader is not None and not isinstance(leader, str):
        c.err("S0003", (*where, "leader"), "`leader` must be the name of another vehicle")
        leader = None
    profile = _profile(c, v.get("speed_profile"), (*where, "speed_profile"), speed)
    tl = v.get("target_lane")
    if tl is not None:
        tl = c.integer(v, "target_lane", where, 0, lo=0, hi=MAX_LANES - 1)
        if tl >= road.lanes:
            c.err("S0017", (*where, "target_lane"), f"target lane {tl} is not on the road")
    group = c.integer(v, "group", where, 0, lo=0, hi=MAX_GROUP)
    addr = c.integer(v, "address", where, -1, lo=0, hi=MAX_ADDRESS) if "address" in v else -1
    if car is None or not role or not all(math.isfinite(x) for x in (s, d, speed)):
        return None
    return VehicleSpec(name, car, role, lane, s, d, speed, laws, params, leader, profile,
                       tl, group, addr)


def _platoon(c: _Checker, p: object, where: Path, defaults: dict[str, Any],
             cars: dict[str, Car], road: Road, k: int) -> list[VehicleSpec]:
    """A platoon (leader + followers in one lane) and its joiners alongside."""
    if not isinstance(p, dict):
        c.err("S0003", where, "each [[platoons]] entry must be a table")
        return []
    c.table(p, where, PLATOON_KEYS)
    name = c.string(p, "name", where, f"p{k + 1}")
    car_name = c.string(p, "car", where, str(defaults.get("car") or "prius"))
    car = _car(c, car_name, (*where, "car") if "car" in p else where, cars)
    lane = c.integer(p, "lane", where, 0, lo=0, hi=MAX_LANES - 1)
    s0 = c.num(p, "s_m", where, None, lo=-MAX_POSITION_M, hi=MAX_POSITION_M, unit="m")
    if "speed_m_s" in p or "speed_m_s" not in defaults:
        speed = c.num(p, "speed_m_s", where, None, lo=0, hi=MAX_SPEED_M_S, unit="m/s")
    else:
        speed = defaults["speed_m_s"]
    size = c.integer(p, "size", where, 5, lo=1, hi=MAX_PER_GROUP)
    spacing = c.num(p, "spacing_m", where, 10.0, lo=0, strict_lo=True, hi=MAX_SPACING_M, unit="m")
    nj = c.integer(p, "joiners", where, 0, lo=0, hi=MAX_PER_GROUP - 1)
    jl = c.integer(p, "joiner_lane", where, lane + 1 if lane + 1 < road.lanes else max(lane - 1, 0),
                   lo=0, hi=MAX_LANES - 1)
    ahead = c.num(p, "joiner_ahead_m", where, 4.0, lo=-MAX_SPACING_M, hi=MAX_SPACING_M, unit="m")
    group = c.integer(p, "group", where, min(k, MAX_GROUP), lo=0, hi=MAX_GROUP)
    for ln, key in ((lane, "lane"), (jl, "joiner_lane")):
        if ln >= road.lanes:
            c.err("S0017", (*where, key), f"lane {ln} is not on the road (it has {road.lanes} lanes)")
    if nj > max(size - 1, 0):
        c.err("S0003", (*where, "joiners"), f"{nj} joiners for {size - 1} followers: each joiner "
              "merges in front of a follower")
        nj = max(size - 1, 0)
    if size + nj > MAX_PER_GROUP:
        c.err("S0018", (*where, "size"), f"a platoon of {size} and {nj} joiners is "
              f"{size + nj} vehicles; a bus addresses at most {MAX_PER_GROUP}")
        return []
    laws = _laws(c, p.get("laws"), (*where, "laws"), defaults.get("laws", DEFAULT_LAWS))
    jlaws = _laws(c, p.get("joiner_laws"), (*where, "joiner_laws"), laws)
    params = _params(c, p.get("params"), (*where, "params"), defaults.get("params", {}))
    if car is None or not all(math.isfinite(x) for x in (s0, speed, spacing, ahead)):
        return []
    out: list[VehicleSpec] = []
    s = s0
    prev: str | None = None
    pos: list[float] = []
    for i in range(size):
        role = "Leader" if i == 0 else "Follower"
        nm = f"{name}.{i}"
        out.append(VehicleSpec(nm, car, role, lane, s, float(road.lane_centre(lane)), speed,
                               laws, params, prev, Profile(speed), None, group, -1))
        pos.append(s)
        prev = nm
        s -= car.length_m + spacing
    for j in range(nj):
        sj = pos[j + 1] + ahead
        out.append(VehicleSpec(f"{name}.j{j + 1}", car, "Joiner", jl,
                               sj, float(road.lane_centre(jl)), speed, jlaws, params, None,
                               Profile(speed), lane, group, -1))
    return out


def _addressed(vehicles: list[VehicleSpec]) -> list[VehicleSpec]:
    """Give every vehicle without an address the next free one in its group (from 1)."""
    used: dict[int, set[int]] = {}
    for v in vehicles:
        if v.address >= 0:
            used.setdefault(v.group, set()).add(v.address)
    out = []
    nxt: dict[int, int] = {}
    for v in vehicles:
        if v.address < 0:
            a = nxt.get(v.group, 1)
            while a in used.get(v.group, set()):
                a += 1
            used.setdefault(v.group, set()).add(a)
            nxt[v.group] = a + 1
            from dataclasses import replace
            v = replace(v, address=a)
        out.append(v)
    return out


def _cross_checks(c: _Checker, vehicles: list[VehicleSpec], where_of: list[Path], road: Road,
                  roles: tuple[str, ...] | None,
                  role_params: dict[str, tuple[str, ...]] | None) -> None:
    names: dict[str, int] = {}
    for i, v in enumerate(vehicles):
        if v.name in names:
            c.err("S0015", (*where_of[i], "name"), f"two vehicles are called `{v.name}`")
        names.setdefault(v.name, i)
    for i, v in enumerate(vehicles):
        if v.leader is not None:
            j = names.get(v.leader)
            if j is None:
                c.err("S0015", (*where_of[i], "leader"), f"`{v.name}`'s leader `{v.leader}` is "
                      "not a vehicle of the scenario")
            elif vehicles[j].group != v.group:
                c.err("S0015", (*where_of[i], "leader"), f"`{v.name}` and its leader "
                      f"`{v.leader}` are in different groups (buses)")
            elif j == i:
                c.err("S0015", (*where_of[i], "leader"), f"`{v.name}` cannot follow itself")
    check_against_spec(c, vehicles, where_of, roles, role_params)
    groups: dict[int, int] = {}
    for v in vehicles:
        groups[v.group] = groups.get(v.group, 0) + 1
    for g, n in groups.items():
        if n > MAX_PER_GROUP:
            c.err("S0018", (), f"group {g} has {n} vehicles; a bus addresses at most "
                  f"{MAX_PER_GROUP} (split the fleet into groups)")
    # overlapping bodies at the start (same road, rectangles along s and d)
    order = sorted(range(len(vehicles)), key=lambda i: vehicles[i].s_m)
    for a_pos, a in enumerate(order):
        va = vehicles[a]
        for b in order[a_pos + 1:]:
            vb = vehicles[b]
            if vb.s_m - va.car.rear_overhang_m - 20.0 > va.s_m + va.car.front_m:
                break
            ov_s = (va.s_m + va.car.front_m > vb.s_m - vb.car.rear_overhang_m
                    and vb.s_m + vb.car.front_m > va.s_m - va.car.rear_overhang_m)
            ov_d = abs(va.d_m - vb.d_m) < 0.5 * (va.car.width_m + vb.car.width_m)
            if ov_s and ov_d:
                first, second = (a, b) if where_of[a] <= where_of[b] else (b, a)
                c.err("S0014", (*where_of[second], "s_m") if where_of[second][0] == "vehicles"
                      else where_of[second],
                      f"`{vehicles[second].name}` overlaps `{vehicles[first].name}` at the start "
                      f"(s = {vehicles[second].s_m:g} m and {vehicles[first].s_m:g} m, lane "
                      f"offsets {vehicles[second].d_m:g} and {vehicles[first].d_m:g} m)")


def check_against_spec(c: _Checker, vehicles: list[VehicleSpec], where_of: list[Path],
                       roles: tuple[str, ...] | None,
                       role_params: dict[str, tuple[str, ...]] | None) -> None:
    if roles is None:
        return
    for i, v in enumerate(vehicles):
        at = where_of[i]
        if v.role not in roles:
            c.err("S0013", (*at, "role") if at[0] == "vehicles" else at,
                  f"role `{v.role}` is not defined by the spec (its roles: {', '.join(roles)})")
            continue
        known = (role_params or {}).get(v.role, ())
        for p in v.params:
            if p not in known:
                c.err("S0016", (*at, "params", p) if at[0] == "vehicles" else at,
                      f"`{p}` is not a parameter of the spec's automata"
                      + (f" (they have: {', '.join(known)})" if known else " (they have none)"))
