"""Message sequence charts of π-level traffic: one lifeline per vehicle, an
arrow per offer (solid), taken (dashed) and broadcast (to every other
lifeline).  The verifier draws counterexamples with it, ``picc can msc``
draws a run's log (events from :func:`picc.can.logs.read_pi_events`).

    >>> from picc.can.msc import MscEvent, render_text
    >>> print(render_text([MscEvent(0.1, "bcast", 3, None, "c3.1")]))  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from picc.runtime.transport import Broadcast, Message, Offer, Taken, Withdraw
from picc.runtime.values import show

KINDS = ("offer", "taken", "withdraw", "bcast", "note")


@dataclass(frozen=True, slots=True)
class MscEvent:
    """One π-level message: ``src`` to ``dst`` (None: broadcast), at ``time`` [s]
    (or a step number); ``copies`` counts the frames that carried it."""

    time: float
    kind: str
    src: int
    dst: int | None
    label: str
    copies: int = 1
    acked: float | None = None


def label_of(m: Message) -> str:
    """How a π message reads on a chart: ``c3.1<V2, True>``, ``taken #4``, ``<c3.1>``."""
    if isinstance(m, Offer):
        vals = ", ".join(show(v) for v in m.values)
        return f"{show(m.chan)}<{vals}>" if m.values else show(m.chan)
    if isinstance(m, Taken):
        return f"#{m.seq}"
    if isinstance(m, Withdraw):
        return f"#{m.seq}"
    return "<" + ", ".join(show(v) for v in m.values) + ">"


def events_from_messages(messages: Iterable[tuple[float, Message]]) -> list[MscEvent]:
    """Chart events from ``(time, message)`` pairs (a verifier trace, a run)."""
    out = []
    for t, m in messages:
        if isinstance(m, Broadcast):
            out.append(MscEvent(t, "bcast", m.src, None, label_of(m)))
        else:
            kind = ("offer" if isinstance(m, Offer) else
                    "withdraw" if isinstance(m, Withdraw) else "taken")
            out.append(MscEvent(t, kind, m.src, m.dst, label_of(m)))
    return out


def _lifelines(events: Sequence[MscEvent], vehicles: Sequence[int] | None) -> list[int]:
    if vehicles is not None:
        return list(vehicles)
    seen = {e.src for e in events} | {e.dst for e in events if e.dst is not None}
    return sorted(seen)


def render_text(events: Sequence[MscEvent], vehicles: Sequence[int] | None = None,
                width: int = 12) -> str:
    """The chart as text: a column per vehicle, a row per event."""
    lanes = _lifelines(events, vehicles)
    col = {v: i * width + width // 2 for i, v in enumerate(lanes)}
    total = width * len(lanes)
    lines = ["time [s]  " + "".join(f"V{v}".center(width) for v in lanes)]
    for e in sorted(events, key=lambda e: e.time):
        row = [" "] * total
        for c in col.values():
            row[c] = "|"
        s = col.get(e.src)
        if s is None:
            continue
        if e.kind == "note" or (e.dst is not None and e.dst not in col):
            row[s] = "#"
        elif e.dst is None:                       # broadcast: to every other lifeline
            lo, hi = min(col.values()), max(col.values())
            for i in range(lo, hi + 1):
                if row[i] == " ":
                    row[i] = "~"
            for v, c in col.items():
                row[c] = "o" if v == e.src else "*"
        else:
            d = col[e.dst]
            lo, hi = sorted((s, d))
            dash = "-" if e.kind == "offer" else "."
            for i in range(lo + 1, hi):
                row[i] = dash
            row[s] = "o"
            row[d] = ">" if d > s else "<"
        extra = f" (x{e.copies})" if e.copies > 1 else ""
        lines.append(f"{e.time:8.3f}  " + "".join(row).rstrip().ljust(total)
                     + f"  {e.kind} {e.label}{extra}")
    return "\n".join(lines) + "\n"


def render_png(events: Sequence[MscEvent], path: str, vehicles: Sequence[int] | None = None,
               title: str = "") -> None:
    """The chart as a PNG through matplotlib (Agg backend; rows in time order)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lanes = _lifelines(events, vehicles)
    x = {v: i for i, v in enumerate(lanes)}
    evs = sorted(events, key=lambda e: e.time)
    height = max(3.0, 0.45 * len(evs) + 1.5)
    fig, ax = plt.subplots(figsize=(2.2 * max(len(lanes), 2) + 2.5, height))
    n = len(evs)
    for v, i in x.items():
        ax.plot([i, i], [0.5, n + 0.5], color="0.6", lw=1, zorder=1)
        ax.text(i, 0.1, f"V{v}", ha="center", va="bottom", fontsize=11, weight="bold")
    for row, e in enumerate(evs, start=1):
        if e.src not in x:
            continue
        s = x[e.src]
        targets = [x[v] for v in lanes if v != e.src] if e.dst is None else (
            [x[e.dst]] if e.dst in x else [])
        style = {"offer": "-", "taken": "--", "withdraw": "-.", "bcast": ":"}.get(e.kind, "-")
        color = {"offer": "tab:blue", "taken": "tab:green", "bcast": "tab:orange"}.get(
            e.kind, "black")
        for d in targets:
            ax.annotate("", xy=(d, row), xytext=(s, row),
                        arrowprops={"arrowstyle": "->", "linestyle": style, "color": color,
                                    "lw": 1.4})
        mid = (s + (sum(targets) / len(targets) if targets else s)) / 2
        extra = f" ×{e.copies}" if e.copies > 1 else ""
        ax.text(mid, row - 0.12, f"{e.label}{extra}", ha="center", va="bottom", fontsize=8,
                color=color)
        ax.text(-0.6, row, f"{e.time:.3f}", ha="right", va="center", fontsize=7, color="0.3")
    ax.set_xlim(-1.3, len(lanes) - 0.4)
    ax.set_ylim(n + 1, -0.2)
    ax.axis("off")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
