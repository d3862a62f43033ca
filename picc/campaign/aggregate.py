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
        axis = _numeric_axis(c, recs)
        if axis is not None:
            out.append(f"  by {axis}:")
            groups: dict[Any, list[dict[str, Any]]] = defaultdict(list)
            for r in ok:
                groups[r[axis]].append(r)
            for v in sorted(groups, key=lambda x: (str(type(x)), x)):
                g = groups[v]
                jr = sum(r["joins_requested"] for r in g)
                jc = sum(r["joins_completed"] for r in g)
                gp = [r["min_gap_m"] for r in g if r["min_gap_m"] is not None]
                out.append(f"    {v!s:>10}: {_runs(len(g))}, joins {jc}/{jr} completed, "
                           f"least gap {min(gp) if gp else math.nan:.3f} m")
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
    recs = [r for r in _rows(cols, rows) if r["status"] == "ok"]
    if not recs:
        return []
    written = []
    axis = _numeric_axis(c, recs)
    if axis is not None and any(r["joins_requested"] for r in recs):
        joins: dict[Any, list[int]] = defaultdict(lambda: [0, 0, 0])
        for r in recs:
            g = joins[r[axis]]
            g[0] += r["joins_completed"]
            g[1] += r["joins_aborted"]
            g[2] += r["joins_unfinished"]
        xs = sorted(joins, key=lambda x: (str(type(x)), x))
        labels = [f"{x:g}" if isinstance(x, float) else str(x) for x in xs]
        fig, ax = plt.subplots(figsize=(7, 4))
        bottom = [0] * len(xs)
        for k, (name, colour) in enumerate((("completed", "tab:green"),
                                            ("aborted", "tab:red"),
                                            ("unfinished", "tab:orange"))):
            vals = [joins[x][k] for x in xs]
            ax.bar(labels, vals, bottom=bottom, label=name, color=colour)
            bottom = [b + v for b, v in zip(bottom, vals)]
        ax.set_ylim(0, max(bottom) * 1.35 if max(bottom) else 1)    # room for the legend
        ax.set_xlabel(axis)
        ax.set_ylabel("joins (all runs)")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))      # counts
        ax.set_title(f"{c.name}: joins against {axis}")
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
    if reqs and axis is not None:
        fig, ax = plt.subplots(figsize=(7, 4))
        for col in reqs:
            pts = [(r[axis], r[col]) for r in recs if r[col] is not None]
            if pts and all(isinstance(x, (int, float)) for x, _ in pts):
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
