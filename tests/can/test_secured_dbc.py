"""A run's DBC with authenticated frames (``[can] security``): every V2V
message as the CAN layer sends it — its own signals where they were, then
the freshness value and the truncated MAC — so that cantools decodes a
sealed frame into the codec's fields, the freshness's low bytes and the MAC,
for every message, every layout the scenario allows, and random values."""

from __future__ import annotations

import dataclasses

import cantools
import pytest
from can_harness import platoon
from can_programs import polyadic
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can import ids
from picc.can.codegen import catalogue_of, load_interface
from picc.can.dbc import build_run_database, dbc_text, load_dbc, render_dbc, secured_length
from picc.can.frames import FD_LENGTHS
from picc.can.secoc import TICKS_PER_S, Authenticator, Security

VEHICLES = [("L", 1), ("F1", 2), ("J1", 6)]
KEY = bytes(range(32))
# (freshness bytes, MAC bytes, window): the defaults, the extremes, a MAC in two signals
LAYOUTS = [(2, 4, 1.0), (1, 3, 0.005), (4, 16, 1.0), (2, 9, 1.0)]


@pytest.fixture(scope="module", params=["platoon", "polyadic"])
def program(request):
    """The catalogue (without polyadic's 64-byte offer, which no trailer fits:
    see the last test) and the codec."""
    p = platoon() if request.param == "platoon" else polyadic()
    cat = catalogue_of(p)
    fits = tuple(m for m in cat.messages if m.length + 4 + 16 <= 64)
    return dataclasses.replace(cat, messages=fits), load_interface(p, request.param)


@pytest.mark.parametrize("fv, mac, window", LAYOUTS)
def test_the_secured_layout_of_every_message(program, fv: int, mac: int, window: float) -> None:
    cat, _ = program
    db = build_run_database(cat, VEHICLES, secured=(fv, mac))
    # the text cantools writes reads back the same (what the command line sees)
    db = cantools.database.load_string(dbc_text(db), strict=True)
    by_type = {m.name: m for m in cat.messages}
    for dbm in db.messages:
        m = by_type[next(n for n in by_type if dbm.name == n or dbm.name.startswith(n + "_"))]
        names = [s.name for s in dbm.signals]
        if m.bus != "v2v":                                       # the vehicle bus: as it was
            assert dbm.length == m.length and "SECOC_FV" not in names, dbm.name
            continue
        end = m.length + fv + mac
        assert dbm.length == secured_length(m, (fv, mac)) >= end, dbm.name
        assert dbm.length in FD_LENGTHS and dbm.is_fd == (dbm.length > 8), dbm.name
        assert names[:len(m.fields)] == [f.name for f in m.fields], dbm.name
        sig = {s.name: s for s in dbm.signals}
        assert (sig["SECOC_FV"].start, sig["SECOC_FV"].length) == (8 * m.length, 8 * fv)
        macs = [s for s in dbm.signals if s.name.startswith("SECOC_MAC")]
        assert [s.name for s in macs] == (["SECOC_MAC"] if mac <= 8
                                          else ["SECOC_MAC_1", "SECOC_MAC_2"])
        assert macs[0].start == 8 * (m.length + fv)
        assert sum(s.length for s in macs) == 8 * mac and all(s.length <= 64 for s in macs)
    bus = db.dbc.attributes["BusType"].value
    assert bus == ("CAN FD" if any(m.is_fd for m in db.messages) else "CAN")


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_cantools_decodes_sealed_frames_with_the_secured_dbc(program, data) -> None:
    cat, codec = program
    fv, mac, window = data.draw(st.sampled_from(LAYOUTS))
    db = build_run_database(cat, VEHICLES, secured=(fv, mac))
    tx = Authenticator(Security(KEY, mac_bytes=mac, fv_bytes=fv, window_s=window))
    now = data.draw(st.floats(0.0, 1e5))
    for m in cat.messages:
        if m.bus != "v2v":
            continue
        raw = [data.draw(st.integers(f.raw_min, f.raw_max)) for f in m.fields]
        pdu = getattr(codec, f"pack_{m.name.lower()}")(*raw)
        # as build_run_database lists it: PDU2 without, a π broadcast to all
        da = 0 if m.pf >= 240 else ids.GLOBAL_ADDRESS if m.kind == "bcast" else 6
        can_id = m.base_id | da << 8 | 2
        frame = tx.seal(can_id, pdu, now)
        dbm = db.get_message_by_frame_id(can_id)
        assert dbm.length == len(frame), m.name
        got = dbm.decode(frame, decode_choices=False, scaling=False)
        assert [got[f.name] for f in m.fields] == raw, m.name
        fresh = tx._mine                                   # what seal put under the MAC
        assert got["SECOC_FV"] == fresh & ((1 << 8 * fv) - 1)
        assert abs(fresh - now * TICKS_PER_S) <= TICKS_PER_S   # the sender's clock
        tail = frame[len(pdu) + fv:len(pdu) + fv + mac]
        parts = [got[k] for k in sorted(got) if k.startswith("SECOC_MAC")]
        assert b"".join(p.to_bytes(min(8, mac - 8 * i), "little")
                        for i, p in enumerate(parts)) == tail, m.name


def test_a_frame_no_trailer_fits_is_refused_with_its_name() -> None:
    cat = catalogue_of(polyadic())                       # an offer of 18 values: 64 bytes
    with pytest.raises(ValueError, match="PI_OFFER_18 .64 bytes. with 2 freshness and 4 MAC"):
        build_run_database(cat, VEHICLES, secured=(2, 4))


def test_the_spec_dbc_can_be_secured_too(program, tmp_path) -> None:
    """For a deployment whose endpoints authenticate: the spec's DBC (one message
    per type, the null source address) with the same layout as a run's."""
    cat, codec = program
    path = tmp_path / "secured.dbc"
    path.write_text(render_dbc(cat, "spec", secured=(2, 4)), encoding="utf-8")
    db = load_dbc(str(path))
    tx = Authenticator(Security(KEY))
    for m in cat.messages:
        dbm = db.get_message_by_name(m.name)
        assert dbm.length == secured_length(m, (2, 4)), m.name
        if m.bus != "v2v":
            continue
        raw = [f.raw_min for f in m.fields]
        frame = tx.seal(m.base_id | 5, getattr(codec, f"pack_{m.name.lower()}")(*raw), 1.0)
        got = dbm.decode(frame, decode_choices=False, scaling=False)
        assert [got[f.name] for f in m.fields] == raw, m.name
        assert got["SECOC_FV"] == tx._mine & 0xFFFF                 # its freshness, 1 s in
