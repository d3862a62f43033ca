"""What runs on a worker: one run of a campaign, from its overrides to its row.

A worker gets the campaign's :class:`Base` once (the base scenario's parsed
TOML and the text of its spec and the files the spec imports) and then, per
run, only the run's number, key and overrides.  It lays the files out once
under a private temporary folder at their own absolute paths, so that the
scenario's relative ``spec`` path resolves as it does on the submitting
machine, and compiles the spec once: :func:`picc.sim.compiled.load` keeps
the imported controllers for the life of the process.  Nothing is read from
the submitting machine's disk, so a worker on another host needs only picc
installed.
"""

from __future__ import annotations

import os
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from picc.diagnostics import Diagnostics, SourceMap

from .overrides import OverrideError, apply


@dataclass(frozen=True)
class Base:
    """What every run of a campaign shares (sent to each worker once)."""

    digest: str
    scenario_path: str
    data: dict[str, Any]
    files: dict[str, str]


_ROOTS: dict[tuple[str, int], Path] = {}


def _root(base: Base) -> Path:
    """This process's copy of the campaign's files.  Per process: workers
    forked from a warmed process inherit its table, and two of them running
    the same run (a warm-up, a retried task) in one folder would write,
    read and delete each other's scenario file."""
    key = (base.digest, os.getpid())
    root = _ROOTS.get(key)
    if root is None:
        root = Path(tempfile.mkdtemp(prefix=f"picc-campaign-{base.digest[:8]}-"))
        for p, text in base.files.items():
            target = root / p.lstrip("/\\")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
        _ROOTS[key] = root
    return root


def scenario_file(base: Base, index: int, overrides: dict[str, Any]) -> Path:
    """The run's scenario, written beside the base scenario's mirror."""
    data = apply(base.data, overrides)
    root = _root(base)
    src = root / base.scenario_path.lstrip("/\\")
    path = src.with_name(f"{src.stem}.run{index}{src.suffix}")
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def figures(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's figures that go into a campaign's table (one value each)."""
    j, c = summary["joins"], summary["can"]
    errs = [v["spacing_error_max_m"] for v in summary["per_vehicle"]
            if v["spacing_error_max_m"] is not None]
    totals = [pj["phases"]["total_s"] for pj in summary["per_join"]
              if pj["phases"]["total_s"] is not None]
    row: dict[str, Any] = {
        "sim_time_s": summary["sim_time_s"],
        "vehicles": summary["vehicles"],
        "joins_requested": j["requested"], "joins_completed": j["completed"],
        "joins_aborted": j["aborted"], "joins_unfinished": j["unfinished"],
        "collisions": summary["collisions"],
        "min_gap_m": summary["min_gap_m"],
        "time_below_floor_s": summary["time_below_floor_s"],
        "min_time_headway_s": summary["min_time_headway_s"],
        "min_ttc_s": summary["min_ttc_s"],
        "spacing_error_max_m": max(errs) if errs else None,
        "join_time_max_s": max(totals) if totals else None,
        "settle_s": settle_time(summary),
        "can_frames": c["frames"], "can_lost": c["lost"],
        "can_max_bus_load": c["max_bus_load"], "can_latency_max_s": c["latency_max_s"],
        "pi_messages": c["pi_messages"],
        "mpc_failures": summary["mpc"]["failures"],
        "unanswered_services": summary["unanswered_services"],
        "trace_sha256": summary["trace_sha256"],
    }
    for name, req in summary.get("requirements", {}).items():
        row[f"req_{name}"] = req["robustness"]
    return row


def settle_time(summary: dict[str, Any]) -> float | None:
    """When the run's last join ended, completed or aborted (simulated
    seconds); None while a join is unfinished at the run's end, 0 with no join."""
    ends = []
    for pj in summary["per_join"]:
        if pj["status"] == "completed":
            ends.append(pj["phases"]["total_s"])
        elif pj["status"] == "aborted":
            ends.append(pj["aborted_at_s"] if pj["aborted_at_s"] is not None
                        else pj["requested_at_s"] or 0.0)
        else:
            return None
    return max(ends) if ends else 0.0


def warm(base: Base) -> None:
    """Make this process ready for the campaign's runs without making one: the
    simulator imported, the base scenario checked (its requirements' STL
    parsed) and its spec's compiled controllers loaded.  Workers forked from
    a warm process start with all of it.  A base that does not prepare is
    left to its runs, which record the error."""
    from picc.sim import loop, report  # noqa: F401 - imported for the forked workers
    from picc.sim.prepare import prepare

    path = None
    try:
        path = scenario_file(base, -1, {})
        prepare(str(path), Diagnostics(), SourceMap())
    except Exception:  # noqa: BLE001, S110 - each run reports what is wrong with the base
        pass
    finally:
        if path is not None:
            path.unlink(missing_ok=True)


def run_one(base: Base, index: int, key: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """One run: its record (``status`` ok or error, the figures, or the error)."""
    from picc.sim import report
    from picc.sim.loop import run as run_loop
    from picc.sim.prepare import prepare

    t0 = time.perf_counter()
    c0 = time.process_time()
    rec: dict[str, Any] = {"index": index, "key": key, "status": "error", "error": None}
    root = ""
    path = None
    try:
        try:
            path = scenario_file(base, index, overrides)
        except OverrideError as e:
            rec["error"] = f"C0006: {e}"
            return rec
        root = str(_root(base))
        diags, sources = Diagnostics(), SourceMap()
        prepared = prepare(str(path), diags, sources)
        if prepared is None:
            errs = diags.errors()
            first = errs[0] if errs else None
            if first is None:
                rec["error"] = "the scenario could not be prepared"
            else:
                more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
                rec["error"] = f"{first.code}: {first.message}{more}"
            return rec
        sc, ctl = prepared
        result = run_loop(sc, ctl)
        rec.update(figures(report.summary(result)))
        rec["status"] = "ok"
    except Exception as e:  # noqa: BLE001 - a failing run is a row, not the campaign's end
        rec["error"] = f"{type(e).__name__}: {e}"
        rec["traceback"] = traceback.format_exc(limit=8)
    finally:
        if rec.get("error") and root:
            rec["error"] = rec["error"].replace(root + os.sep, os.sep).replace(root, "")
        if path is not None:
            path.unlink(missing_ok=True)
        rec["wall_time_s"] = time.perf_counter() - t0
        rec["cpu_time_s"] = time.process_time() - c0     # the whole worker process's
    return rec
