"""What a run reports: the summary (text and JSON), the per-vehicle trace
(CSV), the CAN log (candump ``.log``) and a hash of the trace.

The JSON keys are documented in ``docs/simulator.md`` ("The summary").
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from picc.sim.loop import JoinRecord, Result

BEACON_BITS = 2 * 160          # a beacon is two 8-byte 29-bit frames, worst-case stuffing


def _f(x: float | None, nd: int = 3) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), nd)


def _name(r: Result, i: int | None) -> str | None:
    return r.names[i] if i is not None and i >= 0 else None


def join_summary(r: Result, jr: JoinRecord) -> dict[str, Any]:
    vs = r.scenario.vehicles
    j = jr.joiner
    addr = vs[j].address
    group = vs[j].group
    used = r.messages_sent[j] + sum(
        r_sent for k, r_sent in _sent_to(r, addr, group).items() if k != j)
    phases: dict[str, float | None] = {}
    marks = [("negotiate_s", 0.0, jr.align_at), ("align_s", jr.align_at, jr.wait_at),
             ("wait_for_space_s", jr.wait_at, jr.merge_at), ("merge_s", jr.merge_at, jr.done_at)]
    for key, a, b in marks:
        phases[key] = _f(b - a) if a is not None and b is not None else None
    phases["total_s"] = _f(jr.done_at) if jr.done_at is not None else None
    # aborted: the joiner gave up (a protocol's join_abort command), or the
    # join rule found no place for it
    aborted = jr.aborted_at is not None or (jr.requested_at is not None and jr.picked is None)
    return {
        "joiner": r.names[j],
        "status": "completed" if jr.completed else ("aborted" if aborted else "unfinished"),
        "requested_at_s": _f(jr.requested_at),
        "aborted_at_s": _f(jr.aborted_at),
        "merges_in_front_of": _name(r, jr.picked),
        "expected_leader": _name(r, jr.expected_leader),
        "leader_at_end": _name(r, r.final_leaders[j]),
        "role_at_end": r.final_roles[j],
        "phases": phases,
        "peak_gap_opened_m": _f(jr.peak_gap_m),
        "messages_used": used,
        "join_ok_answers": [{"t_s": _f(t), "vehicle": _name(r, k), "ok": ok}
                            for t, k, ok in jr.answers],
    }


def _sent_to(r: Result, addr: int, group: int) -> dict[int, int]:
    out = {}
    for k, v in enumerate(r.scenario.vehicles):
        if v.group == group:
            out[k] = r.sent_to[k].get(addr, 0)
    return out


def summary(r: Result, started: float | None = None) -> dict[str, Any]:
    """The run's summary as plain data (what ``--json`` prints).  ``started`` is
    the ``time.perf_counter()`` at which the process began its work (the CLI's
    entry point): ``startup_s`` is from then to the loop's first step."""
    sc = r.scenario
    m = r.metrics
    err_max, err_rms = m.spacing()
    vehicles = []
    for i, v in enumerate(sc.vehicles):
        ldr = r.final_leaders[i]
        ratio = None
        if ldr >= 0 and np.isfinite(err_max[i]) and np.isfinite(err_max[ldr]) and err_max[ldr] > 1e-9:
            ratio = _f(err_max[i] / err_max[ldr])
        vehicles.append({
            "name": v.name, "car": v.car.name, "address": v.address, "group": v.group,
            "role_at_start": v.role, "role_at_end": r.final_roles[i],
            "mode_at_end": r.final_modes[i], "leader_at_end": _name(r, ldr),
            "laws": dict(v.laws), "d_x_m": _f(r.d_x[i]),
            "min_gap_m": _f(m.veh_min_gap[i]),
            "peak_accel_m_s2": _f(m.peak_accel[i]), "peak_brake_m_s2": _f(m.peak_brake[i]),
            "peak_jerk_m_s3": _f(m.peak_jerk[i]),
            "saturated_s": _f(m.sat_time[i], 2),
            "spacing_error_max_m": _f(err_max[i]), "spacing_error_rms_m": _f(err_rms[i]),
            "string_ratio": ratio,
            "messages_sent": r.messages_sent[i], "messages_received": r.messages_received[i],
        })
    joins = [join_summary(r, jr) for jr in r.joins]
    completed = sum(1 for j in joins if j["status"] == "completed")
    aborted = sum(1 for j in joins if j["status"] == "aborted")
    frames = sum(b.frames for b in r.bus_stats)
    beacon_rate = len(sc.vehicles) / sc.beacon_period_s
    out: dict[str, Any] = {
        "scenario": sc.name,
        "path": sc.path,
        "seed": r.seed,
        "sim_time_s": _f(r.sim_time_s),
        "wall_time_s": _f(r.wall_time_s),
        "startup_s": _f(r.loop_started - started) if started is not None else None,
        "setup_s": _f(r.setup_s),
        "loop_s": _f(r.loop_s, 4),
        # the loop's own: neither start-up nor the run's setup is in it
        "real_time_factor": _f(r.sim_time_s / r.loop_s if r.loop_s > 0 else None, 1),
        "vehicles": len(sc.vehicles),
        "plant": sc.plant,
        "timing": {"plant_dt_s": sc.plant_dt_s, "control_period_s": sc.control_period_s,
                   "law_period_s": sc.law_period_s,
                   "mpc_period_s": sc.mpc_period_s, "beacon_period_s": sc.beacon_period_s},
        "joins": {"requested": len(joins), "completed": completed, "aborted": aborted,
                  "unfinished": len(joins) - completed - aborted},
        "collisions": len(m.collisions),
        "collision_list": [{"t_s": _f(t), "a": r.names[a], "b": r.names[b]}
                           for t, a, b in m.collisions],
        "min_gap_m": _f(m.min_gap_m),
        "min_gap_at": {"t_s": _f(m.min_gap_at[0]), "vehicle": _name(r, m.min_gap_at[1])},
        "safety_floor_m": sc.floor_m,
        "time_below_floor_s": _f(m.below_floor_s, 2),
        "min_time_headway_s": _f(m.min_headway_s),
        "min_ttc_s": _f(m.min_ttc_s),
        "can": {
            "transport": sc.transport,
            "buses": len(r.bus_stats),
            "bitrate": sc.bitrate,
            "frames": frames,
            "max_bus_load": _f(max((b.max_window_load for b in r.bus_stats), default=0.0), 4),
            "mean_bus_load": _f(max((b.load for b in r.bus_stats), default=0.0), 5),
            "latency_median_s": _f(max((b.latency_median_s for b in r.bus_stats), default=0.0), 6),
            "latency_max_s": _f(max((b.latency_max_s for b in r.bus_stats), default=0.0), 6),
            "lost": sum(b.lost for b in r.bus_stats),
            "pi_messages": sum(r.messages_sent),
        },
        "security": security_summary(r),
        "beacons": {"sent": r.beacons_sent, "period_s": sc.beacon_period_s,
                    "load_at_bitrate": _f(beacon_rate * BEACON_BITS / sc.bitrate, 3)},
        "mpc": {"solves": r.mpc_solves, "failures": r.mpc_failures},
        "unanswered_services": len(r.unanswered_services),
        "events": [{"t_s": _f(t), "vehicle": r.names[i], "kind": kind}
                   for t, i, kind in r.events],
        "pi": _pi_totals(r),
        "trace_sha256": trace_hash(r),
        "notes": [],
        **({"requirements": _requirements(r)} if sc.requirements else {}),
        "per_vehicle": vehicles,
        "per_join": joins,
    }
    out["notes"] = diagnose(r) + remarks(out)
    return out


# the controllers' counters the summary adds up (picc.runtime.io.Stats)
PI_COUNTERS = ("timeouts", "withdrawals", "late_taken", "offers_withdrawn", "late_withdrawals",
               "rejected", "bad_values", "own_frames", "misrouted", "undeliverable",
               "broadcasts_lost")


def _pi_totals(r: Result) -> dict[str, int]:
    """The controllers' π-level counters, summed over the vehicles, and the
    π messages sent into a radio that was off."""
    out = {k: sum(int(s.get(k, 0)) for s in r.pi_stats) for k in PI_COUNTERS}
    out["sent_while_silent"] = sum(r.sent_while_silent)
    return out


# what the endpoints' counters can tell of an attack (docs/security.md)
AUTH_REASONS = ("auth_mac", "auth_replay", "auth_stale", "auth_short", "auth_padding")


def security_summary(r: Result) -> dict[str, Any]:
    """Authentication, rate limits and what the counters detected, summed over
    the vehicles; the bus's own count of frames whose source address is not
    their sender's (only the medium can see that)."""
    dropped: dict[str, int] = {}
    conflicts = repeats = duplicates = 0
    for st in r.endpoint_stats:
        for reason, n in st.get("dropped", {}).items():  # type: ignore[union-attr]
            dropped[reason] = dropped.get(reason, 0) + int(n)
        conflicts += int(st.get("conflicts", 0))
        repeats += int(st.get("bcast_repeats", 0))
        duplicates += int(st.get("duplicates", 0))
    return {
        "authenticated": r.secured,
        "rejected": {k: dropped[k] for k in AUTH_REASONS if dropped.get(k)},
        "rate_limited": dropped.get("rate_limited", 0),
        "conflicting_frames": conflicts,
        "repeated_broadcasts": repeats,
        "duplicates": duplicates,
        "foreign_source_frames": sum(getattr(b, "foreign_source", 0) for b in r.bus_stats),
        "attack_frames": dict(sorted(r.attacks_injected.items())),
    }


# Figures a reader should notice get a note in the summary (``remarks``):
STRING_RATIO_NOTE = 1.5      # a follower's spacing error this many times its leader's, or more
BUS_LOAD_NOTE = 0.5          # a bus busier than this in its busiest 100 ms window
GAP_LOST_FRACTION = 0.3      # a follower "could not keep its gap" below (1 − this)·d_x


def diagnose(r: Result) -> list[str]:
    """Which cars could not keep their gap, and why (their limits against what
    their predecessor did)."""
    m = r.metrics
    notes = []
    for i, v in enumerate(r.scenario.vehicles):
        if r.final_roles[i] != "Follower":
            continue
        floor_i = (1 - GAP_LOST_FRACTION) * r.d_x[i]
        if not m.veh_min_gap[i] < floor_i:
            continue
        ldr = r.final_leaders[i]
        why = []
        car = v.car
        if ldr >= 0 and m.peak_brake[ldr] > car.brake_max_m_s2 - 1e-6:
            why.append(f"its braking limit {car.brake_max_m_s2:.2f} m/s² is below the "
                       f"{m.peak_brake[ldr]:.2f} m/s² {r.names[ldr]} ({r.scenario.vehicles[ldr].car.name}) "
                       "braked at")
        if ldr >= 0 and m.peak_accel[ldr] > car.accel_max_m_s2 - 1e-6 and not why:
            why.append(f"its acceleration limit {car.accel_max_m_s2:.2f} m/s² is below the "
                       f"{m.peak_accel[ldr]:.2f} m/s² {r.names[ldr]} accelerated at")
        if m.sat_time[i] > 0:
            why.append(f"its actuator saturated for {m.sat_time[i]:.1f} s")
        if not why:
            why.append("its gap keeping lagged its predecessor (no actuator limit reached)")
        coll = [t for t, a, b in m.collisions if i in (a, b)]
        tail = f"; collided at t = {coll[0]:.2f} s" if coll else ""
        notes.append(f"{v.name} ({car.name}) could not keep its gap d_x = {r.d_x[i]:g} m"
                     + (f" to {r.names[ldr]}" if ldr >= 0 else "")
                     + f" (min {m.veh_min_gap[i]:.2f} m): " + "; ".join(why) + tail)
    return notes


def remarks(s: dict[str, Any]) -> list[str]:
    """Notes on the figures of a summary a reader should not miss: collisions,
    time under the safety floor, joins that did not complete, string ratios
    of STRING_RATIO_NOTE or more, lost frames, a bus load over BUS_LOAD_NOTE,
    MPC failures and service requests nobody answered."""
    out = []
    if s["collisions"]:
        first = s["collision_list"][0]
        out.append(f"{s['collisions']} collision{'s' if s['collisions'] != 1 else ''}; the first "
                   f"at t = {first['t_s']:g} s between {first['a']} and {first['b']}")
    if s["time_below_floor_s"]:
        out.append(f"a gap was under the safety floor ({s['safety_floor_m']:g} m) for "
                   f"{s['time_below_floor_s']:g} s")
    for pj in s["per_join"]:
        if pj["status"] == "aborted" and pj.get("merges_in_front_of") is None:
            out.append(f"{pj['joiner']}'s join was aborted: no follower to merge in front of")
        elif pj["status"] == "aborted":
            out.append(f"{pj['joiner']}'s join was aborted (it was to merge in front of "
                       f"{pj['merges_in_front_of']})")
        elif pj["status"] != "completed":
            out.append(f"{pj['joiner']}'s join did not finish in the {s['sim_time_s']:g} s run")
    for v in s["per_vehicle"]:
        ratio = v["string_ratio"]
        if ratio is not None and ratio >= STRING_RATIO_NOTE:
            ldr = next(w for w in s["per_vehicle"] if w["name"] == v["leader_at_end"])
            out.append(f"{v['name']}'s largest spacing error ({v['spacing_error_max_m']:.2f} m) is "
                       f"{ratio:.1f} times its leader {ldr['name']}'s "
                       f"({ldr['spacing_error_max_m']:.2f} m): string ratio over "
                       f"{STRING_RATIO_NOTE:g}, the error grew along the string")
    c = s["can"]
    if c["lost"]:
        out.append(f"{c['lost']} CAN frame{'s' if c['lost'] != 1 else ''} lost")
    if c["max_bus_load"] and c["max_bus_load"] > BUS_LOAD_NOTE:
        out.append(f"a bus was {100 * c['max_bus_load']:.0f} % busy in its busiest 100 ms "
                   f"(over {100 * BUS_LOAD_NOTE:.0f} %)")
    if s["mpc"]["failures"]:
        out.append(f"the MPC's QP failed {s['mpc']['failures']} time(s) of "
                   f"{s['mpc']['solves']}: the last move was kept")
    if s["unanswered_services"]:
        out.append(f"{s['unanswered_services']} service request(s) had no answer "
                   "(the simulator answers join_ok only)")
    return out


def _requirements(r: Result) -> dict[str, Any]:
    from picc.campaign.stl import evaluate
    return evaluate(r)


def trace_csv(r: Result) -> str:
    """The per-vehicle trace, one row per vehicle per control period."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time_s", "vehicle", "role", "mode", "leader", "x_m", "y_m", "s_m", "d_m",
                "lane", "lane_offset_m", "speed_m_s", "accel_m_s2", "accel_cmd_m_s2",
                "gap_m", "steer_rad"])
    road = r.scenario.road
    cols = {k: r.trace.array(k) for k in ("x", "y", "s", "d", "v", "a", "a_cmd", "gap", "steer")}
    for p, t in enumerate(r.trace.t):
        d = cols["d"][p]
        lanes = road.lane_of(d)
        off = d - road.lane_centre(lanes)
        for i, name in enumerate(r.names):
            ldr = r.trace.leader[p][i]
            g = cols["gap"][p][i]
            w.writerow([f"{t:.3f}", name, r.trace.role[p][i], r.trace.mode[p][i],
                        r.names[ldr] if ldr >= 0 else "",
                        repr(round(float(cols["x"][p][i]), 4)), repr(round(float(cols["y"][p][i]), 4)),
                        repr(round(float(cols["s"][p][i]), 4)), repr(round(float(d[i]), 4)),
                        int(lanes[i]), repr(round(float(off[i]), 4)),
                        repr(round(float(cols["v"][p][i]), 4)),
                        repr(round(float(cols["a"][p][i]), 4)),
                        repr(round(float(cols["a_cmd"][p][i]), 4)),
                        "" if not np.isfinite(g) else repr(round(float(g), 4)),
                        _cell(cols["steer"][p][i], 5)])
    return buf.getvalue()


def _cell(x: float, nd: int) -> str:
    """A trace value, empty where it is not known (SUMO has no steering angle)."""
    return repr(round(float(x), nd)) if np.isfinite(x) else ""


def trace_hash(r: Result) -> str:
    """SHA-256 of the full-precision trace: equal for equal runs, bit for bit."""
    h = hashlib.sha256()
    h.update(np.asarray(r.trace.t).tobytes())
    for k in sorted(r.trace.cols):
        h.update(r.trace.array(k).tobytes())
    for rows in (r.trace.mode, r.trace.role):
        h.update("\x1f".join("\x1e".join(x) for x in rows).encode())
    h.update(np.asarray(r.trace.leader).tobytes())
    return h.hexdigest()


def write_can_log(r: Result, path: Path) -> int:
    """The run's CAN frames, one channel per bus, in simulated time, in the format
    the suffix names: candump ``.log``, Vector ``.asc`` or ``.blf``
    (:class:`picc.can.logs.RunLog`); returns the count."""
    from picc.can.logs import RunLog
    with RunLog(path, channel="v2v0") as log:
        for g, msg in r.can_frames:
            msg.channel = f"v2v{g}"
            log(msg)
    return log.frames


def write_run_dbc(sc: Any, ctl: Any, path: Path) -> None:
    """The run's DBC beside its log: the spec's messages with the exact IDs of the
    scenario's vehicles (:func:`picc.can.dbc.build_run_database`), so that
    ``cantools decode can.dbc < can.log`` needs no mask; with ``[can] security``
    laid out as the authenticated frames are sent (freshness and MAC signals)."""
    from picc.can.catalogue import build_catalogue
    from picc.can.dbc import build_run_database, dbc_text
    from picc.diagnostics import Diagnostics
    catalogue = build_catalogue(ctl.program, Diagnostics())
    if catalogue is None:          # the spec compiled, so its catalogue builds
        return
    sec = sc.security
    db = build_run_database(catalogue, [(v.name, v.address) for v in sc.vehicles],
                            f"{sc.name}_run",
                            (sec.fv_bytes, sec.mac_bytes) if sec is not None else None)
    path.write_text(dbc_text(db), encoding="utf-8")


# the per-vehicle table's figures: header, width, unit
FIGURE_COLUMNS = (("min gap", 8, "[m]"), ("|e|max", 8, "[m]"), ("ratio", 7, ""),
                  ("brake", 7, "[m/s²]"), ("jerk", 8, "[m/s³]"), ("sat", 6, "[s]"))


def text(s: dict[str, Any]) -> str:
    """The summary as people read it."""
    out = []
    j = s["joins"]
    start = f", start-up {s['startup_s']:.2f} s" if s.get("startup_s") is not None else ""
    n = s["vehicles"]
    out.append(f"{s['scenario']}: {n} vehicle{'s' if n != 1 else ''} on the {s.get('plant', 'bicycle')} plant, "
               f"{s['sim_time_s']:g} s simulated in "
               f"{s['loop_s']:.3f} s ({s['real_time_factor']:g}x real time){start}, "
               f"seed {s['seed']}")
    if j["requested"]:
        out.append(f"  joins: {j['completed']}/{j['requested']} completed, {j['aborted']} aborted, "
                   f"{j['unfinished']} unfinished")
    floor = s["safety_floor_m"]
    mg = s["min_gap_m"]

    def q(x: float | None, unit: str) -> str:    # a figure with its unit, or "none"
        return "none" if x is None else f"{x:g} {unit}"
    out.append(f"  collisions: {s['collisions']}; min gap {q(mg, 'm')} "
               f"(floor {floor:g} m{', BELOW' if mg is not None and mg < floor else ''}); "
               f"min headway {q(s['min_time_headway_s'], 's')}; "
               f"min TTC {q(s['min_ttc_s'], 's')}")
    c = s["can"]
    buses = f"{c['buses']} bus{'es' if c['buses'] != 1 else ''} at {c['bitrate'] // 1000} kbit/s"
    if c["frames"]:
        out.append(f"  CAN: {c['frames']} frames on {buses}, "
                   f"max load {100 * (c['max_bus_load'] or 0):.2f} %, latency median "
                   f"{1000 * (c['latency_median_s'] or 0):.2f} ms / max "
                   f"{1000 * (c['latency_max_s'] or 0):.2f} ms; {c['pi_messages']} π messages")
    else:
        out.append(f"  CAN: no frames on {buses}; {c['pi_messages']} π messages")
    sec = s.get("security")
    if sec and (sec["authenticated"] or sec["attack_frames"] or sec["conflicting_frames"]
                or sec["repeated_broadcasts"] or sec["rate_limited"]):
        rej = ", ".join(f"{k.removeprefix('auth_')} {v}" for k, v in sec["rejected"].items())
        att = ", ".join(f"{k} {v}" for k, v in sec["attack_frames"].items())
        out.append(f"  security: {'authenticated (SecOC-style)' if sec['authenticated'] else 'off'}"
                   f"; rejected {sum(sec['rejected'].values())}{f' ({rej})' if rej else ''}; "
                   f"rate-limited {sec['rate_limited']}; detected: "
                   f"{sec['conflicting_frames']} conflicting frames, "
                   f"{sec['repeated_broadcasts']} repeated broadcasts, "
                   f"{sec['foreign_source_frames']} frames with a foreign source address"
                   + (f"; attack frames sent: {att}" if att else ""))
    for pj in s["per_join"]:
        ph = pj["phases"]
        def fmt(x: float | None) -> str:      # a phase's duration, "-" when not reached
            return "-" if x is None else f"{x:.2f} s"

        def who(name: str | None) -> str:
            return "-" if name is None else name
        peak = pj["peak_gap_opened_m"]
        out.append(f"  join {pj['joiner']}: {pj['status']}, in front of "
                   f"{who(pj['merges_in_front_of'])}, leader {who(pj['leader_at_end'])} "
                   f"(expected {who(pj['expected_leader'])}); "
                   f"negotiate {fmt(ph['negotiate_s'])}, align {fmt(ph['align_s'])}, "
                   f"wait {fmt(ph['wait_for_space_s'])}, merge {fmt(ph['merge_s'])}; "
                   f"peak gap {'-' if peak is None else f'{peak:g} m'}; "
                   f"{pj['messages_used']} messages")
    cols = "".join(name.rjust(w) for name, w, _ in FIGURE_COLUMNS)
    units = "".join(unit.rjust(w) for _, w, unit in FIGURE_COLUMNS)
    head = f"  {'vehicle':<9} {'car':<6} {'role':<9} {'mode':<13} {'leader':<7}"
    out.append(head + cols)
    out.append(" " * len(head) + units)
    for v in s["per_vehicle"]:
        def g(x: Any, w: int, nd: int = 2) -> str:
            return ("-" if x is None else f"{x:.{nd}f}").rjust(w)
        out.append(f"  {v['name']:<9} {v['car']:<6} {v['role_at_end']:<9} {v['mode_at_end']:<13} "
                   f"{(v['leader_at_end'] or '-'):<7}{g(v['min_gap_m'], 8)}{g(v['spacing_error_max_m'], 8)}"
                   f"{g(v['string_ratio'], 7)}{g(v['peak_brake_m_s2'], 7)}{g(v['peak_jerk_m_s3'], 8, 1)}"
                   f"{g(v['saturated_s'], 6, 1)}")
    for name, req in s.get("requirements", {}).items():
        rob = req["robustness"]
        out.append(f"  requirement {name}: {'satisfied' if req['satisfied'] else 'VIOLATED'}, "
                   f"robustness {'-' if rob is None else f'{rob:.4g}'} ({req['formula']})")
    for note in s.get("notes", []):
        out.append(f"  note: {note}")
    return "\n".join(out)
