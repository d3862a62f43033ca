"""Plots of a run (matplotlib, Agg backend, PNG):

* ``gap_speed.png`` — per vehicle, the gap to the vehicle ahead (forward
  range sensor) and the speed over time, with the automaton modes shaded;
* ``lateral.png`` — every vehicle's lateral offset over time, lane centres
  dashed, so lane changes show as steps;
* ``joins.png`` — a join timeline: each joiner's phases as bars.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from picc.sim.loop import Result

MODE_COLOURS = {
    "Drive": "#ffffff", "Follow": "#e8f0fb", "MakeSpace": "#fde2c8", "MergeStart": "#f9c9a0",
    "InitiateJoin": "#dff3d8", "WaitForSpace": "#c4e6b8", "Merge": "#a3d68f",
    "Leaving": "#efd9f5", "Handing": "#efd9f5", "Orphan": "#f6c6c6", "Away": "#e4e4e4",
}
# modes of other specs, in the order they first appear in a run: light
# shades that keep the gap and speed lines readable over them
SPARE_COLOURS = ("#fbe3ec", "#e4dcf3", "#fff3bf", "#d7eef0", "#f3e0d0", "#e6f2c2", "#f0d9f0",
                 "#d9e6d2", "#f8d8d8", "#dde3ea")
PHASES = (("negotiate", "#bbbbbb"), ("align", "#7fb2e5"), ("wait for space", "#f2b36f"),
          ("merge", "#72c06a"))


def _title(r: Result) -> str:
    """The scenario's name, and the plant when it is not the bundled one."""
    plant = r.scenario.plant
    return r.scenario.name if plant == "bicycle" else f"{r.scenario.name} (on {plant.upper()})"


def _spans(modes: list[str], t: np.ndarray) -> list[tuple[float, float, str]]:
    out = []
    start = 0
    for k in range(1, len(modes) + 1):
        if k == len(modes) or modes[k] != modes[start]:
            out.append((float(t[start]), float(t[min(k, len(t) - 1)]), modes[start]))
            start = k
    return out


def mode_colours(r: Result) -> dict[str, str]:
    """A colour for every mode the run's vehicles were in: the platoon's own
    colours for its modes, a spare colour each for the others (grey when there
    are more than the spares), in the legend's order (the platoon's modes in
    the order of their protocol, then the others as they first appear)."""
    seen = dict.fromkeys(m for row in r.trace.mode for m in row)
    out = {m: c for m, c in MODE_COLOURS.items() if m in seen}
    spare = iter(SPARE_COLOURS)
    for m in seen:
        if m not in out:
            out[m] = next(spare, "#eeeeee")
    return out


def gap_speed(r: Result, path: Path) -> None:
    t = np.asarray(r.trace.t)
    gap = r.trace.array("gap")
    v = r.trace.array("v")
    n = len(r.names)
    fig, axes = plt.subplots(n, 2, figsize=(13, 1.55 * n + 0.8), sharex=True, squeeze=False)
    floor = r.scenario.floor_m
    colours = mode_colours(r)
    for i, name in enumerate(r.names):
        modes = [row[i] for row in r.trace.mode]
        for ax in axes[i]:
            for a, b, m in _spans(modes, t):
                ax.axvspan(a, b, color=colours[m], lw=0)
        ag, av = axes[i]
        finite = gap[:, i][np.isfinite(gap[:, i])]
        if len(finite):
            ag.plot(t, gap[:, i], color="#1f4e9c", lw=1.2)
            ag.axhline(r.d_x[i], color="#1f4e9c", ls=":", lw=0.8)
            ag.axhline(floor, color="#c0392b", ls="--", lw=0.8)
        else:           # an empty panel says why
            ag.text(0.5, 0.5, "no vehicle ahead in its lane all run", transform=ag.transAxes,
                    ha="center", va="center", fontsize=9, color="#555555")
        top = max(float(np.percentile(finite, 99)) if len(finite) else 0.0, r.d_x[i]) * 1.3 + 2
        ag.set_ylim(0, min(top, 80))
        label = f"{name}\n({r.scenario.vehicles[i].car.name})"
        roles = [row[i] for row in r.trace.role]
        changes = [k for k in range(1, len(roles)) if roles[k] != roles[k - 1]]
        if changes:                 # a role change: the role it ended in, and when
            k = changes[-1]
            label += f"\n{roles[k]} at {t[k]:.1f} s"
        ag.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=9)
        av.plot(t, v[:, i], color="#2c7d3a", lw=1.2)
        lo, hi = float(v.min()), float(v.max())
        av.set_ylim(lo - 1, hi + 1)
        for ax in (ag, av):
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.3, lw=0.5)
    axes[0][0].set_title("gap to the vehicle ahead [m]  (dotted: d_x, dashed: safety floor)",
                         fontsize=10)
    axes[0][1].set_title("speed [m/s]", fontsize=10)
    axes[-1][0].set_xlabel("time [s]")
    axes[-1][1].set_xlabel("time [s]")
    handles = [Patch(facecolor=c, edgecolor="#999999", label=m) for m, c in colours.items()]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), fontsize=9,
               frameon=False, title="mode", title_fontsize=9)
    fig.suptitle(f"{_title(r)}: gaps and speeds", fontsize=12)
    fig.tight_layout(rect=(0, 0.04, 1, 0.98))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def lane_at_end(r: Result, centres: list[float]) -> list[list[str]]:
    """Per lane, the vehicles whose last lateral position is nearest its centre."""
    last = r.trace.array("d")[-1]
    out: list[list[str]] = [[] for _ in centres]
    for i, name in enumerate(r.names):
        out[int(np.argmin([abs(float(last[i]) - c) for c in centres]))].append(name)
    return out


def lateral(r: Result, path: Path) -> None:
    t = np.asarray(r.trace.t)
    d = r.trace.array("d")
    fig, ax = plt.subplots(figsize=(12, 5))
    road = r.scenario.road
    centres = [float(road.lane_centre(lane)) for lane in range(road.lanes)]
    for lane, c in enumerate(centres):
        ax.axhline(c, color="#888888", ls="--", lw=0.8)
        ax.text(t[-1], c, f" lane {lane}", va="center", fontsize=9, color="#555555")
    # lines on one lane hide each other: say who ends the run in each lane
    for lane, names in enumerate(lane_at_end(r, centres)):
        if names:
            ax.text(t[-1], centres[lane] + 0.08, f"at the end: {', '.join(names)}", ha="right",
                    va="bottom", fontsize=9, color="#333333")
    cmap = plt.get_cmap("tab10")
    for i, name in enumerate(r.names):
        ax.plot(t, d[:, i], lw=1.4, color=cmap(i % 10), label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("lateral offset d [m]")
    ax.set_title(f"{_title(r)}: lateral position (lane changes)")
    ax.legend(ncol=min(len(r.names), 9), fontsize=9, loc="upper center",
              bbox_to_anchor=(0.5, -0.12), frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def join_bars(r: Result) -> list[tuple[int, float, float, str, bool]]:
    """``(row, start, stop, phase, still open)`` per phase bar of the join
    timeline: a phase ends where the next begins; the last one reached ends
    where the join was aborted, or else at the end of the run (open)."""
    out = []
    for row, jr in enumerate(r.joins):
        stop = jr.aborted_at if jr.aborted_at is not None else r.sim_time_s
        marks = [0.0, jr.align_at, jr.wait_at, jr.merge_at, jr.done_at]
        for p, (phase, _) in enumerate(PHASES):
            a, b = marks[p], marks[p + 1]
            if a is None:
                break
            out.append((row, a, b if b is not None else stop, phase,
                        b is None and jr.aborted_at is None))
    return out


def joins(r: Result, path: Path) -> None:
    """Each joiner's phases as bars: a join still under way at the end of the
    run is hatched to the end; an aborted one stops where it was given up,
    marked with a red cross."""
    fig, ax = plt.subplots(figsize=(12, 1.6 + 0.6 * max(len(r.joins), 1)))
    end = r.sim_time_s
    colour_of = dict(PHASES)
    for row, start, stop, phase, open_ in join_bars(r):
        ax.barh(row, stop - start, left=start, color=colour_of[phase], edgecolor="white",
                hatch="//" if open_ else None)
    for row, jr in enumerate(r.joins):
        picked = r.names[jr.picked] if jr.picked is not None else None
        if jr.aborted_at is not None:
            ax.plot([jr.aborted_at], [row], marker="X", color="#c0392b", markersize=11,
                    markeredgecolor="white")
            why = f"aborted at {jr.aborted_at:g} s" + (
                f" (was to merge in front of {picked})" if picked else " (no follower found)")
            ax.text(jr.aborted_at + 0.015 * end, row, why, va="center", fontsize=8, color="#c0392b")
        else:
            ax.text((jr.done_at or end) + 0.3, row, f"in front of {picked or 'nobody'}",
                    va="center", fontsize=8)
    ax.set_yticks(range(len(r.joins)), [r.names[j.joiner] for j in r.joins])
    ax.invert_yaxis()
    ax.set_xlim(0, end * 1.12)
    ax.set_xlabel("time [s]")
    ax.set_title(f"{_title(r)}: join timeline (hatched: not finished when the run ended)")
    handles: list[Artist] = [Patch(color=c, label=lbl) for lbl, c in PHASES]
    if any(j.aborted_at is not None for j in r.joins):
        handles.append(Line2D([], [], marker="X", color="#c0392b", ls="", markersize=9,
                              label="aborted"))
    ax.legend(handles=handles, ncol=len(handles), fontsize=8, loc="upper center",
              bbox_to_anchor=(0.5, -0.35 if len(r.joins) < 3 else -0.2), frameon=False)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_all(r: Result, out: Path) -> list[Path]:
    paths = [out / "gap_speed.png", out / "lateral.png"]
    gap_speed(r, paths[0])
    lateral(r, paths[1])
    if r.joins:
        paths.append(out / "joins.png")
        joins(r, paths[2])
    return paths
