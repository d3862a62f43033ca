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

import math
import re
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import can
from cantools.database.can import Database

from picc.can import catalogue as cat
from picc.can import ids
from picc.can.dbc import build_database, load_dbc
from picc.can.frames import FD_LENGTHS
from picc.can.msc import MscEvent
from picc.diagnostics import line_col, split_lines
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


class LogError(ValueError):
    """A log line picc cannot read: where (line and column from 1) and why."""

    def __init__(self, line: int, column: int, message: str) -> None:
        super().__init__(f"{line}:{column}: {message}")
        self.line = line
        self.column = column
        self.message = message


MAX_LOG_BYTES = 256 * 1024 * 1024
_CANDUMP = re.compile(r"[ \t]*\((?P<ts>[^)]*)\)[ \t]+(?P<chan>\S+)[ \t]+(?P<frame>\S+)"
                      r"(?:[ \t]+(?P<dir>\S+))?[ \t]*")
_HEX = re.compile(r"[0-9A-Fa-f]*")


def read_candump(text: str) -> list[can.Message]:
    """The frames of a candump ``.log`` (``(time) channel ID#DATA``, ``ID#R``,
    ``ID##<flags>DATA`` for CAN FD, ``[R|T]`` after it), checked as a bus
    would: 3 hex digits for an 11-bit ID (at most 7FF), 8 for a 29-bit one,
    at most 8 data bytes in a classic frame and a CAN FD length (0-8, 12,
    16, 20, 24, 32, 48, 64) in an FD frame.  :class:`LogError` names the first
    line that is not such a frame; lines by picc's one rule
    (:data:`picc.diagnostics.LINE_END`)."""
    out = []
    for n, line in enumerate(split_lines(text), 1):
        if not line.strip():
            continue
        m = _CANDUMP.fullmatch(line)
        if m is None:
            raise LogError(n, 1, "not a candump line: expected `(time) channel ID#DATA`")
        try:
            ts = float(m["ts"])
        except ValueError:
            ts = math.nan
        if not math.isfinite(ts) or ts < 0:
            raise LogError(n, m.start("ts") + 1, f"`{m['ts'][:20]}` is not a time in seconds")
        if m["dir"] not in (None, "R", "T"):
            raise LogError(n, m.start("dir") + 1, "after the frame only R (received) or T "
                           "(sent) may follow")
        out.append(_candump_frame(m["frame"], n, m.start("frame") + 1, ts, m["chan"],
                                  m["dir"] != "T"))
    return out


def _candump_frame(frame: str, n: int, col: int, ts: float, chan: str,
                   rx: bool) -> can.Message:
    can_id_text, sep, rest = frame.partition("#")
    if not sep:
        raise LogError(n, col, "a frame is ID#DATA (no `#`)")
    if not can_id_text or _HEX.fullmatch(can_id_text) is None \
            or len(can_id_text) not in (3, 8):
        raise LogError(n, col, f"`{can_id_text[:12]}` is not a CAN ID (3 hex digits for an "
                       "11-bit ID, 8 for a 29-bit one)")
    raw_id = int(can_id_text, 16)
    extended = len(can_id_text) == 8
    if not extended and raw_id > 0x7FF:
        raise LogError(n, col, f"11-bit ID {can_id_text} is above 7FF")
    error = extended and bool(raw_id & 0x20000000)
    if extended and raw_id & 0xC0000000:
        raise LogError(n, col, f"29-bit ID {can_id_text} sets bits above bit 29")
    can_id = raw_id & 0x1FFFFFFF
    at = col + len(can_id_text) + 1
    fd = rest.startswith("#")
    if fd:
        if len(rest) < 2 or rest[1] not in "0123456789ABCDEFabcdef":
            raise LogError(n, at + 1, "a CAN FD frame is ID##<flags>DATA (one hex digit of flags)")
        flags = int(rest[1], 16)
        rest = rest[2:]
        at += 2
    elif rest[:1] in ("R", "r"):
        dlc_text = rest[1:]
        if dlc_text and (not dlc_text.isdigit() or int(dlc_text) > 8):
            raise LogError(n, at + 1, "a remote frame is ID#R or ID#R<DLC 0-8>")
        return can.Message(timestamp=ts, arbitration_id=can_id, is_extended_id=extended,
                           is_remote_frame=True, dlc=int(dlc_text or 0), channel=chan, is_rx=rx)
    hexdata = rest.replace(".", "")
    if _HEX.fullmatch(hexdata) is None:
        bad = next(i for i, ch in enumerate(rest) if ch not in "0123456789ABCDEFabcdef.")
        raise LogError(n, at + bad, f"`{rest[bad]}` in the data: data bytes are hex digits")
    if len(hexdata) % 2:
        raise LogError(n, at, "the data has an odd number of hex digits")
    data = bytes.fromhex(hexdata)
    if fd and len(data) not in FD_LENGTHS:
        raise LogError(n, at, f"{len(data)} data bytes: a CAN FD frame carries 0-8, 12, 16, "
                       "20, 24, 32, 48 or 64")
    if not fd and len(data) > 8:
        raise LogError(n, at, f"{len(data)} data bytes: a classic frame carries at most 8 "
                       "(CAN FD frames are written ID##<flags>DATA)")
    return can.Message(timestamp=ts, arbitration_id=can_id, is_extended_id=extended,
                       is_error_frame=error, data=data, is_fd=fd,
                       bitrate_switch=fd and bool(flags & 1), error_state_indicator=fd and bool(flags & 2),
                       channel=chan, is_rx=rx)


def read_frames(path: str | Path) -> list[can.Message]:
    """The frames of a log, timestamps in simulated time.  A candump ``.log``
    is read by :func:`read_candump` (:class:`LogError` says where it is
    wrong); ``.asc`` and ``.blf`` by python-can."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".log":
        if p.stat().st_size > MAX_LOG_BYTES:
            raise LogError(1, 1, f"the log is over {MAX_LOG_BYTES // 2**20} MiB")
        raw = p.read_bytes()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            head = raw[: e.start].decode("utf-8")
            line, col = line_col(head, len(head))
            raise LogError(line, col, f"not a text log (byte 0x{raw[e.start]:02x})") from None
        return read_candump(text)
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
    msgs = [cat.ack_type(), cat.taken_type(), cat.withdraw_type()]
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
    the database, or not the message's length); IDs matched with
    :data:`picc.can.ids.FRAME_ID_MASK`."""
    db = _database(dbc)
    for m in frames:
        name, sig, _ = decode_one(db, m)
        yield m, name, sig


def decode_one(db: Database, m: can.Message) -> tuple[str | None, dict[str, object], str | None]:
    """``(name, signals, None)`` of a frame the database describes, else
    ``(None, {}, why not)``: a remote or error frame, an 11-bit ID, an ID not
    in the database, or a length that is not the message's."""
    if m.is_error_frame:
        return None, {}, "an error frame"
    if m.is_remote_frame:
        return None, {}, "a remote frame"
    if not m.is_extended_id:
        return None, {}, "an 11-bit ID (picc's frames have 29-bit IDs)"
    try:
        msg = db.get_message_by_frame_id(m.arbitration_id)    # the database's own mask
    except KeyError:
        return None, {}, "not in the DBC"
    if len(m.data) != msg.length:
        return None, {}, f"{len(m.data)} data bytes, but {msg.name} has {msg.length}"
    try:
        sig = msg.decode(bytes(m.data), decode_choices=False)
    except Exception as e:     # noqa: BLE001 - cantools raises many kinds; reported, not fatal
        return None, {}, f"{msg.name} does not decode ({e})"
    return msg.name, dict(sig), None  # type: ignore[arg-type]


def read_pi_events(log_path: str | Path,
                   dbc: str | Path | Database | cat.Catalogue | None = None) -> list[MscEvent]:
    """The π-level messages of a logged run, in order, for a chart."""
    return pi_events(read_frames(log_path), dbc)


_TYPE_NAME = re.compile(r"PI_(?:OFFER|BCAST)_\d+|PI_(?:ACK|TAKEN|WITHDRAW)")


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
        # a run's DBC names each message after its sender and destination
        # (PI_OFFER_1_J1_F1): the message type is the name's catalogue part
        typed = _TYPE_NAME.match(name)
        name = typed.group(0) if typed else name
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
        if name in ("PI_TAKEN", "PI_WITHDRAW") or name.startswith("PI_OFFER_"):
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
            elif name == "PI_WITHDRAW":
                label = f"#{sig['OFFER_SEQ']}"
                kind = "withdraw"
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
