"""A campaign's aggregate report (text, ``report.txt``) and plots: joins
completed/aborted/unfinished against an axis, the distribution of the runs'
minimum gaps, and each requirement's robustness against an axis."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from .spec import Campaign


def _runs(n: int) -> str:
    return f"{n} run{'s' if n != 1 else ''}"


def _rows(cols: list[str], rows: list[list[Any]]) -> list[dict[str, Any]]:
    return [dict(zip(cols, r)) for r in rows]


def _numeric_axis(c: Campaign, recs: list[dict[str, Any]]) -> str | None:
    """The axis plots go against: the first numeric one that is not the seed
    (and has more than one value), else the first with more than one value."""
    cand = [a for a in c.axes if len(set(map(str, a.sweep_values))) > 1]
    for a in cand:
        if a.kind in ("range", "list") and a.path != "scenario.seed" and all(
                isinstance(r[a.name], (int, float)) for r in recs):
            return a.name
    return cand[0].name if cand else None


PLOTS = ("joins.png", "min_gap.png", "robustness.png")
GROUPS_MAX = 60       # more groups than this: the report leaves the last axes out


def _group_axes(c: Campaign, recs: list[dict[str, Any]]) -> list[str]:
    """The axes the report's table goes by: every axis but the seed that takes
    more than one value (a protocol against a loss rate, say), the last ones
    left out while that makes more than GROUPS_MAX groups (the first axes,
    which vary slowest, are what a campaign compares), or the plots' axis
    when there is no such axis."""
    varying = [a.name for a in c.axes if len(set(map(str, a.sweep_values))) > 1
               and a.path != "scenario.seed"]
    while varying:
        if len({tuple(str(r[a]) for a in varying) for r in recs}) <= GROUPS_MAX:
            return varying
        varying.pop()
    axis = _numeric_axis(c, recs)
    return [axis] if axis is not None else []


def _in_axis_order(c: Campaign, by: list[str],
                   keys: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    """Groups in the campaign's order: each axis's values as the file gives them."""
    axes = {a.name: a for a in c.axes}
    order = {a: {str(v): i for i, v in enumerate(axes[a].sweep_values)} for a in by}
    return sorted(keys, key=lambda k: [(order[a].get(str(x), len(order[a])), str(type(x)), x)
                                       for a, x in zip(by, k)])


def _label(key: tuple[Any, ...]) -> str:
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in key)


def _group_line(g: list[dict[str, Any]]) -> str:
    """One group's figures: joins completed / aborted / unfinished, collisions,
    the least gap and when the runs settled (every join ended)."""
    jr = sum(r["joins_requested"] for r in g)
    jc = sum(r["joins_completed"] for r in g)
    ja = sum(r["joins_aborted"] for r in g)
    gp = [r["min_gap_m"] for r in g if r["min_gap_m"] is not None]
    coll = sum(r["collisions"] for r in g)
    line = (f"{_runs(len(g))}, joins {jc}/{jr} completed, {ja} aborted, "
            f"{jr - jc - ja} unfinished, collisions {coll}, "
            f"least gap {min(gp) if gp else math.nan:.3f} m")
    settled = sorted(r["settle_s"] for r in g if r.get("settle_s") is not None)
    if jr:
        line += (f", settled {len(settled)}/{len(g)}" + (
            f" (median {settled[len(settled) // 2]:.1f} s, slowest {settled[-1]:.1f} s)"
            if settled else ""))
    return line


def text(c: Campaign, cols: list[str], rows: list[list[Any]]) -> str:
    recs = _rows(cols, rows)
    ok = [r for r in recs if r["status"] == "ok"]
    failed = [r for r in recs if r["status"] != "ok"]
    out = [f"campaign {c.name}: {_runs(len(recs))}, {len(ok)} ok, {len(failed)} failed"]
    if ok:
        jr = sum(r["joins_requested"] for r in ok)
        jc = sum(r["joins_completed"] for r in ok)
        ja = sum(r["joins_aborted"] for r in ok)
        gaps = [r["min_gap_m"] for r in ok if r["min_gap_m"] is not None]
        coll = sum(1 for r in ok if r["collisions"])
        out.append(f"  joins: {jc}/{jr} completed, {ja} aborted, {jr - jc - ja} unfinished; "
                   f"runs with a collision: {coll}")
        if gaps:
            worst = min(ok, key=lambda r: math.inf if r["min_gap_m"] is None else r["min_gap_m"])
            out.append(f"  min gap: least {min(gaps):.3f} m (run {worst['run']}), median "
                       f"{sorted(gaps)[len(gaps) // 2]:.3f} m")
        for k in [k for k in cols if k.startswith("req_")]:
            vals = [r[k] for r in ok if r[k] is not None]
            if vals:
                worst = min((r for r in ok if r[k] is not None), key=lambda r: r[k])
                sat = sum(1 for v in vals if v > 0)
                out.append(f"  requirement {k[4:]}: satisfied in {sat}/{len(vals)} runs, "
                           f"least robustness {min(vals):.4g} (run {worst['run']})")
        by = _group_axes(c, recs)
        if by:
            out.append(f"  by {', '.join(by)}:")
            groups: dict[tuple[Any, ...], list[dict[str, Any]]] = defaultdict(list)
            for r in ok:
                groups[tuple(r[a] for a in by)].append(r)
            width = max(len(_label(k)) for k in groups)
            for key in _in_axis_order(c, by, list(groups)):
                out.append(f"    {_label(key):>{max(10, width)}}: {_group_line(groups[key])}")
    for r in failed[:10]:
        out.append(f"  run {r['run']} {r['status']}: {r['error']}")
    if len(failed) > 10:
        out.append(f"  ... and {len(failed) - 10} more failed runs (see results.csv)")
    return "\n".join(out)


def plots(c: Campaign, cols: list[str], rows: list[list[Any]], out: Path) -> list[str]:
    """Write the plots; their file names."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    for name in PLOTS:              # a plot this campaign no longer makes is not left stale
        (out / name).unlink(missing_ok=True)
    recs = [r for r in _rows(cols, rows) if r["status"] == "ok"]
    if not recs:
        return []
    written = []
    axis = _numeric_axis(c, recs)
    by = _group_axes(c, recs)
    if by and any(r["joins_requested"] for r in recs):
        joins: dict[tuple[Any, ...], list[int]] = defaultdict(lambda: [0, 0, 0])
        for r in recs:
            g = joins[tuple(r[a] for a in by)]
            g[0] += r["joins_completed"]
            g[1] += r["joins_aborted"]
            g[2] += r["joins_unfinished"]
        xs = _in_axis_order(c, by, list(joins))
        labels = [_label(x) for x in xs]
        slanted = len(xs) > 6 or max(len(lb) for lb in labels) > 10
        fig, ax = plt.subplots(figsize=(max(7.0, 0.45 * len(xs) + 2), 4.6 if slanted else 4))
        bottom = [0] * len(xs)
        for k, (name, colour) in enumerate((("completed", "tab:green"),
                                            ("aborted", "tab:red"),
                                            ("unfinished", "tab:orange"))):
            vals = [joins[x][k] for x in xs]
            ax.bar(labels, vals, bottom=bottom, label=name, color=colour)
            bottom = [b + v for b, v in zip(bottom, vals)]
        ax.set_ylim(0, max(bottom) * 1.35 if max(bottom) else 1)    # room for the legend
        if slanted:
            plt.setp(ax.get_xticklabels(), rotation=35, ha="right")
        title = " and ".join(by)
        ax.set_xlabel(", ".join(by))
        ax.set_ylabel("joins (all runs)")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))      # counts
        ax.set_title(f"{c.name}: joins by {title}")
        ax.legend(ncol=3, loc="upper center")
        fig.tight_layout()
        fig.savefig(out / "joins.png", dpi=110)
        plt.close(fig)
        written.append("joins.png")
    gaps = [r["min_gap_m"] for r in recs if r["min_gap_m"] is not None]
    if gaps:
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(gaps, bins=min(30, max(5, len(gaps) // 3)), color="tab:blue", edgecolor="white")
        floor = c.base.get("safety", {}).get("floor_m", 2.0) if isinstance(
            c.base.get("safety"), dict) else 2.0
        ax.axvline(floor, color="tab:red", ls="--", label=f"safety floor {floor:g} m")
        ax.set_xlabel("least gap of the run [m]")
        ax.set_ylabel("runs")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))      # counts
        ax.set_title(f"{c.name}: minimum gap over {len(gaps)} runs")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "min_gap.png", dpi=110)
        plt.close(fig)
        written.append("min_gap.png")
    reqs = [k for k in cols if k.startswith("req_")]
    series = {col: [(r[axis], r[col]) for r in recs if r[col] is not None]
              for col in reqs} if axis is not None else {}
    series = {col: pts for col, pts in series.items()
              if pts and all(isinstance(x, (int, float)) for x, _ in pts)}
    if series and axis is not None:                # against a numeric axis only
        fig, ax = plt.subplots(figsize=(7, 4))
        for col, pts in series.items():
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], label=col[4:], s=18)
        ax.axhline(0.0, color="black", lw=0.8)
        if all(isinstance(r[axis], int) for r in recs):           # seeds, counts: no 1.25
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(axis)
        ax.set_ylabel("robustness (> 0: satisfied)")
        ax.set_title(f"{c.name}: requirements against {axis}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "robustness.png", dpi=110)
        plt.close(fig)
        written.append("robustness.png")
    return written
