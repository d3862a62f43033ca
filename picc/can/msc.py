"""Message sequence charts of π-level traffic: one lifeline per vehicle, an
arrow per offer (solid), taken (dashed) and broadcast (dotted, to every other
lifeline).  The verifier draws counterexamples with it, ``picc can msc``
draws a run's log (events from :func:`picc.can.logs.read_pi_events`).

Three renderings of the same rows: :func:`render_text` (columns of
characters), :func:`render_png` (matplotlib; pages of at most
``rows_per_page`` rows, a legend, a time axis) and :func:`render_mermaid`
(a Mermaid ``sequenceDiagram``).  Given ``names`` (address -> the
scenario's name), lifelines carry the names and labels read in π terms
with them: an offer of J1's first fresh name carrying F1's identity is
``'J1.c1<F1>`` from J1 to F1, its taken ``took 'J1.c1<F1>``, a broadcast
``'b<J1.c1>``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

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
            # an offer is numbered, so that its taken can name it
            label = f"#{m.seq} {label_of(m)}" if kind == "offer" else label_of(m)
            out.append(MscEvent(t, kind, m.src, m.dst, label))
    return out


def _lifelines(events: Sequence[MscEvent], vehicles: Sequence[int] | None) -> list[int]:
    if vehicles is not None:
        return list(vehicles)
    seen = {e.src for e in events} | {e.dst for e in events if e.dst is not None}
    return sorted(seen)


# ------------------------------------------------------------ π-level labels

_VID = re.compile(r"\bV(\d+)\b")
_CHAN = re.compile(r"\bc(\d+)\.(\d+)\b")
_SEQ = re.compile(r"^#(\d+) ")


def _named(text: str, names: Mapping[int, str]) -> str:
    """``V6`` and ``c6.1`` (vehicle 6, its first fresh name) by the vehicle's name."""
    def vid(m: re.Match[str]) -> str:
        return names.get(int(m.group(1)), m.group(0))

    def chan(m: re.Match[str]) -> str:
        owner = names.get(int(m.group(1)))
        return f"{owner}.c{m.group(2)}" if owner else m.group(0)
    return _VID.sub(vid, _CHAN.sub(chan, text))


def name_of(addr: int, names: Mapping[int, str]) -> str:
    return names.get(addr, f"V{addr}")


@dataclass(frozen=True, slots=True)
class Row:
    """One row of a chart: what happened, from which lifeline to which, in π terms."""

    time: float
    kind: str
    src: int
    dsts: tuple[int, ...]          # every other lifeline for a broadcast; none for a note
    text: str
    copies: int = 1


def rows(events: Sequence[MscEvent], lanes: Sequence[int],
         names: Mapping[int, str] | None = None) -> list[Row]:
    """The chart's rows in time order; labels in π terms (``'x<y>``, ``'b<y>``,
    ``took 'x<y>``), vehicles and their names by ``names`` when given."""
    names = names or {}
    offers: dict[tuple[int, int, str], str] = {}     # (src, dst, "#n") -> its π label
    out = []
    for e in sorted(events, key=lambda e: e.time):
        if e.src not in lanes:
            continue
        label = _named(e.label, names)
        if e.kind == "offer":
            m = _SEQ.match(label)
            body = label[m.end():] if m else label
            text = "'" + body
            if m is not None and e.dst is not None:
                offers[(e.src, e.dst, m.group(1))] = text
            dsts: tuple[int, ...] = (e.dst,) if e.dst is not None and e.dst in lanes else ()
        elif e.kind in ("taken", "withdraw"):
            n = label.rsplit("#", 1)[-1]
            offer = offers.get((e.dst, e.src, n)) if e.dst is not None else None
            verb = "took" if e.kind == "taken" else "withdrew"
            text = f"{verb} {offer}" if offer else f"{verb} offer #{n}"
            dsts = (e.dst,) if e.dst is not None and e.dst in lanes else ()
        elif e.kind == "bcast":
            text = "'b" + (label if label.startswith("<") else f"<{label}>")
            dsts = tuple(v for v in lanes if v != e.src)
        else:
            text, dsts = label, ()
        out.append(Row(e.time, e.kind, e.src, dsts, text, e.copies))
    return out


# ------------------------------------------------------------------- text


def render_text(events: Sequence[MscEvent], vehicles: Sequence[int] | None = None,
                width: int = 12, names: Mapping[int, str] | None = None) -> str:
    """The chart as text: a column per vehicle, a row per event."""
    names = names or {}
    lanes = _lifelines(events, vehicles)
    width = max(width, *(len(name_of(v, names)) + 2 for v in lanes)) if lanes else width
    col = {v: i * width + width // 2 for i, v in enumerate(lanes)}
    total = width * len(lanes)
    lines = ["time [s]  " + "".join(name_of(v, names).center(width) for v in lanes)]
    for r in rows(events, lanes, names):
        row = [" "] * total
        for c in col.values():
            row[c] = "|"
        s = col[r.src]
        if r.kind == "bcast":                     # to every other lifeline
            lo, hi = min(col.values()), max(col.values())
            for i in range(lo, hi + 1):
                if row[i] == " ":
                    row[i] = "~"
            for v, c in col.items():
                row[c] = "o" if v == r.src else "*"
        elif not r.dsts:
            row[s] = "#"
        else:
            d = col[r.dsts[0]]
            lo, hi = sorted((s, d))
            dash = "-" if r.kind == "offer" else "."
            for i in range(lo + 1, hi):
                row[i] = dash
            row[s] = "o"
            row[d] = ">" if d > s else "<"
        extra = f" (x{r.copies})" if r.copies > 1 else ""
        lines.append(f"{r.time:8.3f}  " + "".join(row).rstrip().ljust(total)
                     + f"  {r.kind} {r.text}{extra}")
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------- PNG

STYLE = {  # kind -> (legend text, line style, colour)
    "offer": ("offer: 'x<y> from sender to receiver (acknowledged, resent if lost)", "-",
              "tab:blue"),
    "taken": ("taken: the receiver took the offer; the sender goes on", "--", "tab:green"),
    "withdraw": ("withdraw: the sender gave the offer up", "-.", "tab:red"),
    "bcast": ("broadcast 'b<y> to every vehicle in range", ":", "tab:orange"),
    "note": ("note", "-", "black"),
}
ROWS_PER_PAGE = 60


@dataclass(frozen=True)
class Chart:
    """What :func:`render_png` drew, read back from the figures: for tests and
    for the command's report."""

    files: tuple[str, ...]
    lifelines: tuple[str, ...]
    legend: tuple[str, ...]
    time_axis: str
    rows: int


def page_paths(path: str, pages: int) -> list[str]:
    """``msc.png`` for one page; ``msc-1.png``, ``msc-2.png``... for more."""
    if pages <= 1:
        return [path]
    p = Path(path)
    return [str(p.with_name(f"{p.stem}-{k}{p.suffix}")) for k in range(1, pages + 1)]


def render_png(events: Sequence[MscEvent], path: str, vehicles: Sequence[int] | None = None,
               title: str = "", names: Mapping[int, str] | None = None,
               rows_per_page: int = ROWS_PER_PAGE) -> Chart:
    """The chart as PNG pages through matplotlib (Agg backend): rows in time
    order, one page per ``rows_per_page`` rows, each with every lifeline, a
    legend of the kinds it shows and a time axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = names or {}
    lanes = _lifelines(events, vehicles)
    x = {v: i for i, v in enumerate(lanes)}
    all_rows = rows(events, lanes, names)
    chunks = [all_rows[k:k + rows_per_page] for k in range(0, len(all_rows), rows_per_page)]
    chunks = chunks or [[]]
    files = page_paths(path, len(chunks))
    lifelines: tuple[str, ...] = ()
    legend: tuple[str, ...] = ()
    axis = ""
    for page, (chunk, out) in enumerate(zip(chunks, files), start=1):
        n = len(chunk)
        height = max(3.5, 0.32 * n + 2.2)
        fig, ax = plt.subplots(figsize=(1.6 * max(len(lanes), 2) + 4.5, height))
        for v, i in x.items():
            ax.plot([i, i], [0.4, n + 0.6], color="0.7", lw=1, zorder=1)
            ax.text(i, 0.3, name_of(v, names), ha="center", va="bottom", fontsize=10,
                    weight="bold", gid="lifeline")
        kinds = []
        for row, r in enumerate(chunk, start=1):
            _, style, color = STYLE.get(r.kind, STYLE["note"])
            if r.kind not in kinds:
                kinds.append(r.kind)
            s = x[r.src]
            for d in (x[v] for v in r.dsts):
                ax.annotate("", xy=(d, row), xytext=(s, row),
                            arrowprops={"arrowstyle": "->", "linestyle": style, "color": color,
                                        "lw": 1.2})
            ax.plot([s], [row], marker="s" if not r.dsts else "o", color=color, ms=4,
                    zorder=3)                         # the sender
            extra = f"  ×{r.copies} frames" if r.copies > 1 else ""
            # the label starts at the sender and runs along its arrow (a broadcast's
            # to the right, unless the sender is the last lifeline)
            leftward = bool(r.dsts) and (max(x[v] for v in r.dsts) < s if r.kind != "bcast"
                                         else s == len(lanes) - 1)
            ax.text(s + (-0.06 if leftward else 0.06), row - 0.12, r.text + extra,
                    ha="right" if leftward else "left", va="bottom", fontsize=7.5, color=color)
        ax.set_xlim(-0.6, len(lanes) - 0.4)
        ax.set_ylim(n + 1, -0.4)
        ax.set_xticks([])
        ax.set_yticks(range(1, n + 1), [f"{r.time:.3f}" for r in chunk], fontsize=7)
        ax.set_ylabel("time [s]  (one row per message)")
        for side in ("top", "right", "bottom"):
            ax.spines[side].set_visible(False)
        handles = [Line2D([0], [0], linestyle=STYLE[k][1], color=STYLE[k][2],  # type: ignore[arg-type]
                          lw=1.5, label=STYLE[k][0]) for k in kinds if k in STYLE]
        if handles:
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.01),
                      ncol=1, fontsize=8, frameon=False)
        heading = title or "message sequence chart"
        if len(chunks) > 1:
            heading += f" — page {page} of {len(chunks)}"
        if chunk:
            heading += f" ({chunk[0].time:.2f}–{chunk[-1].time:.2f} s)"
        ax.set_title(heading, fontsize=10)
        fig.tight_layout()
        if page == 1:
            lifelines = tuple(t.get_text() for t in ax.texts if t.get_gid() == "lifeline")
            axis = ax.get_ylabel()
        leg = ax.get_legend()
        legend = tuple(dict.fromkeys(
            (*legend, *((t.get_text() for t in leg.get_texts()) if leg else ()))))
        fig.savefig(out, dpi=100)
        plt.close(fig)
    return Chart(tuple(files), lifelines, legend, axis, len(all_rows))


# ---------------------------------------------------------------- Mermaid

_MERMAID_ID = re.compile(r"[^A-Za-z0-9_]")


def render_mermaid(events: Sequence[MscEvent], vehicles: Sequence[int] | None = None,
                   names: Mapping[int, str] | None = None, title: str = "") -> str:
    """The chart as a Mermaid ``sequenceDiagram``: ``->>`` an offer, ``-->>`` a
    taken, ``-)`` a broadcast (to each other lifeline); each message starts
    with its time."""
    names = names or {}
    lanes = _lifelines(events, vehicles)
    ident = {v: "v" + _MERMAID_ID.sub("_", name_of(v, names)) for v in lanes}
    lines = ["sequenceDiagram"]
    if title:
        lines.append(f"    title {_mermaid_text(title)}")
    lines += [f"    participant {ident[v]} as {_mermaid_text(name_of(v, names))}"
              for v in lanes]
    arrow = {"offer": "->>", "taken": "-->>", "withdraw": "--x", "bcast": "-)"}
    for r in rows(events, lanes, names):
        text = _mermaid_text(f"{r.time:.3f} s {r.text}" + (f" (x{r.copies})"
                                                           if r.copies > 1 else ""))
        if not r.dsts:
            lines.append(f"    Note over {ident[r.src]}: {text}")
        for d in r.dsts:
            lines.append(f"    {ident[r.src]}{arrow.get(r.kind, '->>')}{ident[d]}: {text}")
    return "\n".join(lines) + "\n"


def _mermaid_text(text: str) -> str:
    """Text Mermaid shows as it is: ``;`` and ``#`` are its own syntax."""
    return re.sub(r"[#;]", lambda m: f"#{ord(m.group())};", text)
