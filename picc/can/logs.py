"""Logs of a run's traffic through python-can's ``can.Logger`` / ``can.LogReader``
(format by suffix, ``docs/sources.md``, "Log formats"): candump
``.log`` (the default: lossless, read by can-utils and ``cantools decode``),
Vector ``.asc`` and ``.blf``.

Timestamps are simulated time.  BLF stores absolute times, so simulated time
is shifted onto :data:`BLF_EPOCH` when written and back when read here.  ASC
stores times relative to its first event: picc writes an event at simulated
time 0 first, so the file's relative times are simulated time (python-can's
reader gives relative times by default).  The ASC header's ``date`` line is
python-can's wall clock, the only thing in a log that is not repeatable.

:func:`read_pi_events` turns a log into π-level chart events: a frame with
the counter its stream expects next is a new message, a repeat is a
retransmission (counted in ``copies``), an ACK marks when it got through.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import can
from cantools.database.can import Database

from picc.can import catalogue as cat
from picc.can import ids
from picc.can.dbc import build_database, load_dbc
from picc.can.msc import MscEvent
from picc.runtime.values import Chan, Vid, show

BLF_EPOCH = 1_767_225_600.0          # 2026-01-01T00:00:00Z
SUFFIXES = (".log", ".asc", ".blf")


class RunLog:
    """A listener writing every frame it is given (e.g. ``SimBus.add_listener``)
    to ``path``; the suffix picks the format."""

    def __init__(self, path: str | Path, channel: str = "can0") -> None:
        self.path = Path(path)
        if not self.path.suffix:
            self.path = self.path.with_suffix(".log")        # candump is the default
        suffix = self.path.suffix.lower()
        if suffix not in SUFFIXES:
            raise ValueError(f"log format {suffix!r}: picc writes {', '.join(SUFFIXES)}")
        self.shift = BLF_EPOCH if suffix in (".blf", ".asc") else 0.0
        kwargs: dict[str, object] = {"channel": channel} if suffix == ".log" else {}
        self.writer = can.Logger(str(self.path), **kwargs)
        if suffix == ".asc":
            # ASC times are relative to the first event: make that simulated time 0
            self.writer.log_event("picc simulated time", timestamp=BLF_EPOCH)  # type: ignore[attr-defined]
        self.frames = 0

    def __call__(self, msg: can.Message) -> None:
        if self.shift:
            msg = can.Message(timestamp=msg.timestamp + self.shift,
                              arbitration_id=msg.arbitration_id,
                              is_extended_id=msg.is_extended_id, data=msg.data,
                              is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
                              is_rx=msg.is_rx, channel=msg.channel)
        self.writer.on_message_received(msg)
        self.frames += 1

    def close(self) -> None:
        self.writer.stop()

    def __enter__(self) -> RunLog:  # noqa: PYI034 - a final class
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_log(path: str | Path, messages: Iterable[can.Message]) -> int:
    """Write ``messages`` to ``path``; the number written."""
    with RunLog(path) as log:
        for m in messages:
            log(m)
        return log.frames


def read_frames(path: str | Path) -> list[can.Message]:
    """The frames of a log, timestamps in simulated time."""
    p = Path(path)
    suffix = p.suffix.lower()
    kwargs: dict[str, object] = {"relative_timestamp": True} if suffix == ".asc" else {}
    shift = BLF_EPOCH if suffix == ".blf" else 0.0
    out = []
    for m in can.LogReader(str(p), **kwargs):
        if shift:
            m.timestamp -= shift
        out.append(m)
    return out


def generic_catalogue() -> cat.Catalogue:
    """The π protocol frames of every arity (their layout is fixed by the rule),
    beacons and in-vehicle frames: enough to read any picc log without its DBC."""
    msgs = [cat.ack_type(), cat.taken_type()]
    msgs += [cat.offer_type(n) for n in range(19)]
    msgs += [cat.bcast_type(n) for n in range(20)]
    msgs += cat.beacon_types(())
    msgs.sort(key=lambda m: m.base_id)
    return cat.Catalogue(tuple(msgs), "-", (), (), (), ())


def _database(dbc: str | Path | Database | cat.Catalogue | None) -> Database:
    if dbc is None:
        return build_database(generic_catalogue())
    if isinstance(dbc, Database):
        return dbc
    if isinstance(dbc, cat.Catalogue):
        return build_database(dbc)
    return load_dbc(str(dbc))


def _value(sig: dict[str, int], i: int) -> object:
    tag, addr, serial = sig[f"V{i}_TAG"], sig[f"V{i}_ADDR"], sig[f"V{i}_SERIAL"]
    if tag == cat.TAG_CHAN:
        return Chan(addr, serial)
    if tag == cat.TAG_VID:
        return Vid(addr)
    return bool(addr)


def decode_frames(frames: Iterable[can.Message],
                  dbc: str | Path | Database | cat.Catalogue | None = None
                  ) -> Iterable[tuple[can.Message, str | None, dict[str, object]]]:
    """``(frame, message name or None, signals)`` for each frame (None: not in
    the database); IDs matched with :data:`picc.can.ids.FRAME_ID_MASK`."""
    db = _database(dbc)
    for m in frames:
        if not m.is_extended_id or m.is_error_frame or m.is_remote_frame:
            yield m, None, {}
            continue
        try:
            msg = db.get_message_by_frame_id(m.arbitration_id & ids.FRAME_ID_MASK)
            sig = msg.decode(bytes(m.data), decode_choices=False)
        except Exception:     # noqa: BLE001 - any undecodable frame is reported, not fatal
            yield m, None, {}
            continue
        yield m, msg.name, dict(sig)  # type: ignore[arg-type]


def read_pi_events(log_path: str | Path,
                   dbc: str | Path | Database | cat.Catalogue | None = None) -> list[MscEvent]:
    """The π-level messages of a logged run, in order, for a chart."""
    return pi_events(read_frames(log_path), dbc)


def pi_events(frames: Iterable[can.Message],
              dbc: str | Path | Database | cat.Catalogue | None = None) -> list[MscEvent]:
    """:func:`read_pi_events` over frames already read."""
    events: list[MscEvent] = []
    expect: Counter[tuple[int, int]] = Counter()      # (src, dst) -> next stream index
    last: dict[tuple[int, int], int] = {}             # (src, dst) -> index of its last event
    bseen: dict[int, list[tuple[int, float]]] = {}
    for frame, name, sig in decode_frames(frames, dbc):
        if name is None:
            continue
        fid = ids.unpack(frame.arbitration_id)
        src, dst, t = fid.sa, fid.ps, frame.timestamp
        seq = int(sig.get("SEQ", 0))  # type: ignore[call-overload]
        if name == "PI_ACK":
            k = last.get((dst, src))
            if k is not None and events[k].acked is None:
                e = events[k]
                events[k] = MscEvent(e.time, e.kind, e.src, e.dst, e.label, e.copies, t)
            continue
        if name.startswith("PI_BCAST_"):
            recent = [(s, ts) for s, ts in bseen.get(src, []) if t - ts <= 1.0]
            if any(s == seq for s, _ in recent):
                continue
            bseen[src] = recent + [(seq, t)]
            n = int(name.rsplit("_", 1)[1])
            label = "<" + ", ".join(show(_value(sig, i)) for i in range(1, n + 1)) + ">"  # type: ignore[arg-type]
            events.append(MscEvent(t, "bcast", src, None, label))
            continue
        if name == "PI_TAKEN" or name.startswith("PI_OFFER_"):
            pair = (src, dst)
            if seq != expect[pair] & 0xF:                 # a retransmission
                k = last.get(pair)
                if k is not None:
                    e = events[k]
                    events[k] = MscEvent(e.time, e.kind, e.src, e.dst, e.label,
                                         e.copies + 1, e.acked)
                continue
            if name == "PI_TAKEN":
                label = f"#{sig['OFFER_SEQ']}"
                kind = "taken"
            else:
                n = int(name.rsplit("_", 1)[1])
                chan = show(Chan(int(sig["CHAN_OWNER"]), int(sig["CHAN_SERIAL"])))  # type: ignore[call-overload]
                vals = ", ".join(show(_value(sig, i)) for i in range(1, n + 1))  # type: ignore[arg-type]
                label = f"{chan}<{vals}>" if n else chan
                label = f"#{expect[pair]} {label}"
                kind = "offer"
            expect[pair] += 1
            last[pair] = len(events)
            events.append(MscEvent(t, kind, src, dst, label))
    return events
