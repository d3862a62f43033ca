"""CAN frame physics: the exact bit length of a concrete frame (with its bit
stuffing), the worst case, and arbitration.

Facts from ``docs/sources.md`` ("CAN frame physics"):

* classic frame, before stuffing, with the 3-bit inter-frame space:
  ``47 + 8n`` bits (11-bit ID) or ``67 + 8n`` (29-bit ID);
* worst case with stuffing: ``g + 8n + 13 + (g + 8n - 1) // 4`` with
  ``g = 34`` (11-bit) or ``54`` (29-bit);
* the lower identifier wins arbitration.

:func:`frame_bits` builds the frame's bit sequence, SOF to the end of the CRC,
computes the CRC-15, counts the stuff bits (after five equal bits a
complementary bit is inserted, which itself starts a new run), and adds the
unstuffed tail (CRC delimiter, ACK slot and delimiter, 7-bit EOF, 3-bit IFS).

CAN FD frames (ISO 11898-1:2015) stuff dynamically from SOF to the end of the
data field, then carry a 4-bit stuff count and a CRC-17 (up to 16 data bytes)
or CRC-21 with *fixed* stuff bits (one before the stuff count and one after
every four bits), whose number does not depend on the bits' values.  With
bit-rate switching the part from BRS to the CRC delimiter runs at the data bit
rate; :func:`frame_time_s` accounts for that.
"""

from __future__ import annotations

from typing import NamedTuple

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)  # by DLC


_FITS = tuple(next(length for length in FD_LENGTHS if length >= n) for n in range(65))


def fd_length(n: int) -> int:
    """The smallest CAN FD payload length (12, 16, ... 64) holding ``n`` bytes."""
    if n <= 64:
        return _FITS[n] if n >= 0 else 0
    raise ValueError(f"{n} bytes do not fit a CAN FD frame (at most 64)")


def dlc_of(n: int) -> int:
    """The DLC code of a payload of ``n`` bytes (``n`` must be a valid length)."""
    return FD_LENGTHS.index(n)


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def crc15(bits: list[int]) -> int:
    """The classic CAN CRC-15 (polynomial 0x4599, initial value 0) of a bit sequence."""
    crc = 0
    for b in bits:
        top = ((crc >> 14) & 1) ^ b
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= 0x4599
    return crc


def stuff_count(bits: list[int]) -> int:
    """How many stuff bits the transmitter inserts into ``bits`` (bit by bit:
    :func:`_stuff_step` from its "no bit yet" state)."""
    return _stuff_step(10, bits)[1]


def _crc15_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 7
        for _ in range(8):
            crc = ((crc << 1) ^ 0x4599) & 0x7FFF if crc & 0x4000 else (crc << 1) & 0x7FFF
        table.append(crc)
    return tuple(table)


_CRC15 = _crc15_table()


def crc15_int(value: int, nbits: int) -> int:
    """:func:`crc15` of the ``nbits``-bit sequence ``value`` (most significant bit
    first): the leading ``nbits % 8`` bits one by one, then a table per byte."""
    crc = 0
    lead = nbits % 8
    for i in range(lead - 1, -1, -1):
        top = ((crc >> 14) & 1) ^ ((value >> (nbits - lead + i)) & 1)
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= 0x4599
    table = _CRC15
    for byte in (value & ((1 << (nbits - lead)) - 1)).to_bytes((nbits - lead) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ table[((crc >> 7) ^ byte) & 0xFF]
    return crc


# Stuffing as a state machine over bytes: a state is (last bit, run length 1..5)
# -> index 2 * (run - 1) + bit; state 10 is "no bit yet".  For each state and
# byte: the state after it and the stuff bits inserted.
def _stuff_step(state: int, bits: list[int]) -> tuple[int, int]:
    last, run = (-1, 0) if state == 10 else (state % 2, state // 2 + 1)
    count = 0
    for b in bits:
        if b == last:
            run += 1
        else:
            last, run = b, 1
        if run == 5:
            count += 1
            last, run = 1 - b, 1          # the stuff bit starts a new run
    return 2 * (run - 1) + last, count


_STUFF = tuple(tuple(_stuff_step(st, [(byte >> (7 - i)) & 1 for i in range(8)])
                     for byte in range(256)) for st in range(11))


def stuff_count_int(value: int, nbits: int) -> int:
    """:func:`stuff_count` of the ``nbits``-bit sequence ``value``, a byte at a time."""
    lead = nbits % 8
    state, count = _stuff_step(10, [(value >> (nbits - 1 - i)) & 1 for i in range(lead)]) \
        if lead else (10, 0)
    table = _STUFF
    for byte in (value & ((1 << (nbits - lead)) - 1)).to_bytes((nbits - lead) // 8, "big"):
        state, n = table[state][byte]
        count += n
    return count


def header_bits(can_id: int, extended: bool, dlc: int, fd: bool = False,
                brs: bool = True) -> list[int]:
    """SOF, arbitration and control fields of a data frame."""
    bits = [0]                                     # SOF (dominant)
    if extended:
        bits += _bits(can_id >> 18, 11)            # base ID
        bits += [1, 1]                             # SRR, IDE (recessive)
        bits += _bits(can_id & 0x3FFFF, 18)        # ID extension
        bits += [0]                                # RTR (classic) / RRS (FD)
        bits += [1, 0] if fd else [0, 0]           # FDF/r1 res/r0
    else:
        bits += _bits(can_id, 11)
        bits += [0, 0]                             # RTR/RRS, IDE
        bits += [1, 0] if fd else [0]              # FDF, res  /  r0
    if fd:
        bits += [1 if brs else 0, 0]               # BRS, ESI (error active)
    bits += _bits(dlc, 4)
    return bits


class FrameBits(NamedTuple):
    """A frame's length: ``nominal`` bits at the arbitration bit rate and ``data``
    bits at the data bit rate (0 for classic frames); ``stuff`` of them stuff bits.
    (A named tuple: one is made per frame on the simulated bus.)"""

    nominal: int
    data: int
    stuff: int

    @property
    def total(self) -> int:
        return self.nominal + self.data


def frame_bits_reference(can_id: int, data: bytes, extended: bool = True) -> FrameBits:
    """:func:`frame_bits` of a classic frame, bit by bit on lists (the
    readable version the fast one is tested against)."""
    head = header_bits(can_id, extended, len(data))
    region = head + [b for byte in data for b in _bits(byte, 8)]
    region += _bits(crc15(region), 15)
    stuffed = stuff_count(region)
    return FrameBits(len(region) + stuffed + 13, 0, stuffed)


# The same machine as flat tables for :func:`frame_bits`: entry ``(state << k) | v``
# (``v`` a ``k``-bit chunk) holds ``((next state << k) << 4) | stuff bits``, so
# the next lookup's base is the entry shifted right by 4.
def _flat_stuff_table(k: int) -> tuple[int, ...]:
    flat = []
    for st in range(16):
        for v in range(1 << k):
            if st > 10:
                flat.append(0)                     # no such state (padding to a power of 2)
                continue
            nxt, n = _stuff_step(st, [(v >> (k - 1 - i)) & 1 for i in range(k)])
            flat.append((nxt << k) << 4 | n)
    return tuple(flat)


_STUFF8 = _flat_stuff_table(8)
_STUFF7 = _flat_stuff_table(7)
# what the header (SOF .. DLC) leaves: by (ID, extended, FD, BRS, length)
# (by one integer: ID << 10 | length << 3 | extended << 2 | FD << 1 | BRS)
_HEADS: dict[int, tuple[int, ...]] = {}


def _head(can_id: int, extended: bool, fd: bool, brs: bool, n: int) -> tuple[int, ...]:
    """The stuffing state (as a :data:`_STUFF8` base) and stuff bits after a data
    frame's header, then for classic frames the CRC-15 over it, for CAN FD the
    bits and stuff bits at the nominal rate (SOF .. BRS) with BRS."""
    dlc = dlc_of(n) if fd else n
    head = header_bits(can_id, extended, dlc, fd, brs)
    state, count = _stuff_step(10, head)
    if not fd:
        out: tuple[int, ...] = (state << 8, count, crc15(head))
    elif brs:
        nominal = len(head) - 5                    # SOF .. BRS (ESI and the DLC follow)
        out = (state << 8, count, nominal, stuff_count(head[:nominal]), len(head))
    else:
        out = (state << 8, count, 0, 0, len(head))
    if len(_HEADS) >= 4096:
        _HEADS.clear()
    _HEADS[can_id << 10 | n << 3 | extended << 2 | fd << 1 | brs] = out
    return out


def frame_bits(can_id: int, data: bytes, extended: bool = True, fd: bool = False,
               brs: bool = True) -> FrameBits:
    """The exact length of one data frame, including stuff bits and the 3-bit IFS."""
    return FrameBits(*data_frame_bits(can_id, data, extended, fd, brs))


def data_frame_bits(can_id: int, data: bytes, extended: bool = True, fd: bool = False,
                    brs: bool = True) -> tuple[int, int, int]:
    """:func:`frame_bits` as a plain ``(nominal, data, stuff)`` tuple (the
    simulated bus's hot path: no object per frame).

    The header's stuffing state (and CRC) are kept per identifier and length;
    the data bytes (and a classic frame's CRC) then go through the stuffing
    machine a byte at a time (:data:`_STUFF8`): the same count as
    :func:`frame_bits_reference` / :func:`frame_bits_fd_reference`."""
    n = len(data)
    if not fd and n > 8:
        raise ValueError(f"a classic CAN frame carries at most 8 bytes, not {n}")
    head = _HEADS.get(can_id << 10 | n << 3 | extended << 2 | fd << 1 | brs)
    if head is None:
        head = _head(can_id, extended, fd, brs, n)
    base, count = head[0], head[1]
    table = _STUFF8
    if not fd:
        crc, crc_table = head[2], _CRC15
        for byte in data:
            e = table[base | byte]
            count += e & 15
            base = e >> 4
            crc = ((crc << 8) & 0x7FFF) ^ crc_table[((crc >> 7) ^ byte) & 0xFF]
        e = table[base | crc >> 7]                 # the CRC's first 8 bits, then 7
        count += (e & 15) + (_STUFF7[(e >> 5) | (crc & 0x7F)] & 15)
        nbits = (39 if extended else 19) + 8 * n + 15
        return (nbits + count + 13, 0, count)
    # FD: dynamic stuffing to the end of the data; then stuff count + CRC with
    # fixed stuff bits; then CRC delimiter (data rate), ACK, ACK delim, EOF, IFS.
    for byte in data:
        e = table[base | byte]
        count += e & 15
        base = e >> 4
    crc_len = 17 if n <= 16 else 21
    fixed = 1 + (4 + crc_len) // 4
    tail_data = 4 + crc_len + fixed + 1            # stuff count, CRC, fixed stuff, CRC delim
    tail_nominal = 1 + 1 + 7 + 3                   # ACK slot, ACK delim, EOF, IFS
    nbits = head[4] + 8 * n
    if brs:
        nominal_bits, nom_stuff = head[2], head[3]
        return (nominal_bits + nom_stuff + tail_nominal,
                nbits - nominal_bits + (count - nom_stuff) + tail_data, count + fixed)
    return (nbits + count + tail_data + tail_nominal, 0, count + fixed)


def frame_bits_fd_reference(can_id: int, data: bytes, extended: bool = True,
                            brs: bool = True) -> FrameBits:
    """:func:`frame_bits` of a CAN FD frame, bit by bit on lists (the readable
    version the fast one is tested against)."""
    n = len(data)
    dlc = dlc_of(n)
    head = header_bits(can_id, extended, dlc, True, brs)
    body: list[int] = []
    for byte in data:
        body += _bits(byte, 8)
    # FD: dynamic stuffing to the end of the data; then stuff count + CRC with
    # fixed stuff bits; then CRC delimiter (data rate), ACK, ACK delim, EOF, IFS.
    region = head + body
    dyn = stuff_count(region)
    crc_len = 17 if n <= 16 else 21
    fixed = 1 + (4 + crc_len) // 4
    tail_data = 4 + crc_len + fixed + 1            # stuff count, CRC, fixed stuff, CRC delim
    tail_nominal = 1 + 1 + 7 + 3                   # ACK slot, ACK delim, EOF, IFS
    if brs:
        # nominal: SOF .. BRS ; data: ESI .. CRC delimiter
        brs_index = len(head) - 6                  # position of BRS (ESI + 4 DLC follow)
        nominal_bits = brs_index + 1
        data_bits = len(region) - nominal_bits
        # stuff bits fall on both sides; attribute them by position
        nom_stuff = stuff_count(region[:nominal_bits])
        return FrameBits(nominal_bits + nom_stuff + tail_nominal,
                         data_bits + (dyn - nom_stuff) + tail_data, dyn + fixed)
    return FrameBits(len(region) + dyn + tail_data + tail_nominal, 0, dyn + fixed)


# An error frame: a 6-bit error flag, up to 6 more dominant bits as the other
# nodes answer it, the 8-bit error delimiter and the 3-bit inter-frame space.
ERROR_FRAME_BITS = FrameBits(6 + 6 + 8 + 3, 0, 0)


def remote_frame_bits(can_id: int, extended: bool = True, dlc: int = 0) -> FrameBits:
    """The exact length of a classic remote frame (RTR recessive, no data
    field; the DLC is the length asked for)."""
    head = header_bits(can_id, extended, dlc & 0xF)
    head[32 if extended else 12] = 1                 # RTR recessive
    region = head + _bits(crc15(head), 15)
    stuffed = stuff_count(region)
    return FrameBits(len(region) + stuffed + 13, 0, stuffed)


def any_frame_bits(can_id: int, data: bytes, extended: bool = True, fd: bool = False,
                   brs: bool = True, remote: bool = False, error: bool = False,
                   dlc: int = 0) -> FrameBits:
    """:func:`frame_bits` for every frame a python-can bus carries: remote and
    error frames too, and a CAN FD payload of a length between the DLC steps
    (13 bytes) timed as the controller sends it, padded to the next (16)."""
    if error:
        return ERROR_FRAME_BITS
    if remote:
        return remote_frame_bits(can_id, extended, dlc)
    if fd and len(data) not in FD_LENGTHS:
        data = data + bytes(fd_length(len(data)) - len(data))
    return frame_bits(can_id, data, extended, fd, brs)


def frame_time_s(bits: FrameBits, bitrate: float, data_bitrate: float | None = None) -> float:
    """How long the frame occupies the bus [s]."""
    return bits.nominal / bitrate + (bits.data / (data_bitrate or bitrate) if bits.data else 0.0)


def unstuffed_bits(n: int, extended: bool = True) -> int:
    """Classic frame length without stuffing (``47 + 8n`` / ``67 + 8n``)."""
    return (67 if extended else 47) + 8 * n


def worst_case_bits(n: int, extended: bool = True) -> int:
    """Classic frame length with the most stuff bits possible (Davis et al. 2007)."""
    g = 54 if extended else 34
    return g + 8 * n + 13 + (g + 8 * n - 1) // 4


def arbitration_key(can_id: int, extended: bool) -> tuple[int, int, int]:
    """What arbitration compares, most significant first: the 11-bit base ID,
    then RTR (dominant, standard frame) against SRR (recessive, extended), then
    the 18-bit extension.  The lowest key wins; for 29-bit frames alone it is
    the order of the identifiers."""
    if extended:
        return (can_id >> 18, 1, can_id & 0x3FFFF)
    return (can_id, 0, 0)


def arbitration_winner(frames: list[tuple[int, bool]]) -> int:
    """The index of the ``(can_id, extended)`` frame that wins arbitration
    (for equal keys, the first queued; two senders must never share an ID)."""
    return min(range(len(frames)), key=lambda i: (arbitration_key(*frames[i]), i))
