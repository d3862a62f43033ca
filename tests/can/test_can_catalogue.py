"""The example spec's catalogue and DBC (golden files), identifier rules,
and the E05xx errors for specs and scenarios that cannot be allocated.

Refresh the golden files with::

    PICC_REFRESH_GOLDEN=1 .venv/bin/pytest tests/can/test_can_catalogue.py
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from can_harness import platoon
from can_programs import polyadic, program_of

from picc.can import ids
from picc.can.catalogue import build_catalogue, check_addresses, describe
from picc.can.codegen import CatalogueError, render
from picc.diagnostics import Diagnostics
from picc.runtime.ir import Bcast, Send

GOLDEN = Path(__file__).parent / "golden"


def _golden(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("PICC_REFRESH_GOLDEN"):
        path.write_text(text)
    assert path.exists(), f"no golden file {path}; run with PICC_REFRESH_GOLDEN=1"
    assert text == path.read_text(), f"{name} differs from the golden file"


def _catalogue(program):
    d = Diagnostics()
    cat = build_catalogue(program, d)
    assert cat is not None and not d.has_errors
    return cat


def test_example_catalogue_golden() -> None:
    _golden("platoon.catalogue.txt", describe(_catalogue(platoon())))


def test_example_dbc_golden() -> None:
    _golden("platoon.dbc", render(platoon(), "platoon")["platoon.dbc"])


def test_example_interface_golden() -> None:
    _golden("platoon.can_interface.py.txt", render(platoon(), "platoon")["can_interface.py"])


def test_rendering_is_deterministic() -> None:
    assert render(platoon(), "platoon") == render(platoon(), "platoon")


def test_example_catalogue_contents() -> None:
    cat = _catalogue(platoon())
    names = [m.name for m in cat.messages]
    # the platoon spec outputs 0 and 1 values point-to-point ('y, 'y<id>) and
    # broadcasts one ('b<x>)
    for n in ("PI_ACK", "PI_TAKEN", "PI_OFFER_0", "PI_OFFER_1", "PI_BCAST_1",
              "PI_BEACON_KIN", "PI_BEACON_POSE", "VEH_MOTION", "VEH_RANGE", "CTRL_TARGET",
              "CTRL_COMMAND", "CTRL_SERVICE_REQ", "VEH_SERVICE_ANS"):
        assert n in names
    assert not any(m.fd for m in cat.messages)       # all fit classic frames
    assert set(cat.commands) >= {"drive", "keep_dist", "set_ldr"}
    assert "join_ok" in cat.services
    assert cat.by_name("CTRL_COMMAND").arity == 1    # set_ldr<v>
    assert "FollowerHA.MakeSpace" in cat.modes


def test_ids_unique_per_sender_and_protocol_outranks_beacons() -> None:
    cat = _catalogue(platoon())
    v2v = [m for m in cat.messages if m.bus == "v2v"]
    seen: dict[int, tuple[str, int]] = {}
    for m in cat.messages:
        for sa in (0, 1, 7, 253):
            for da in ((0, 5, 253) if m.addressed else (0,)):
                can_id = m.frame_id(sa, da)
                assert ids.unpack(can_id).sa == sa
                assert can_id not in seen, (m.name, seen.get(can_id))
                seen[can_id] = (m.name, sa)
    protocol = [m for m in v2v if m.kind in ("ack", "taken", "offer", "bcast")]
    beacons = [m for m in v2v if m.kind.startswith("beacon")]
    assert max(m.frame_id(253, 253) for m in protocol) < min(m.frame_id(0) for m in beacons)
    assert all(m.pf < 240 for m in protocol) and all(m.pf >= 240 for m in beacons)
    # masking off PS and SA recovers the DBC's ID
    assert all(m.frame_id(9, 4) & ids.FRAME_ID_MASK == m.base_id for m in cat.messages)


def test_ids_stable_across_specs() -> None:
    """An offer of n values has the same ID whatever else a spec contains."""
    a = _catalogue(platoon()).by_name("PI_OFFER_1").base_id
    b = _catalogue(program_of([Send(0, (1,), 1), Send(0, (1, 1, 1), 1)])).by_name(
        "PI_OFFER_1").base_id
    assert a == b == ids.pack(ids.PRIO_PROTOCOL, ids.PF_OFFER + 1, 0, 0)


def test_fd_frames_for_polyadic_messages() -> None:
    cat = _catalogue(polyadic())
    assert cat.by_name("PI_OFFER_2").length == 12 and cat.by_name("PI_OFFER_2").fd
    assert cat.by_name("PI_OFFER_18").length == 64
    assert 'BA_ "BusType" "CAN FD";' in render(polyadic(), "p")["p.dbc"]


def test_message_that_never_fits_is_E0501() -> None:
    program = program_of([Send(0, (1,) * 19, 1)])
    d = Diagnostics()
    assert build_catalogue(program, d) is None
    [e] = d.errors()
    assert e.code == "E0501" and "at most 18 values" in e.message
    assert (e.span.path, e.span.line) == ("<test>.pi", 1)
    with pytest.raises(CatalogueError, match="E0501"):
        render(program, "x")
    d2 = Diagnostics()
    assert render(program, "x", d2) == {} and d2.errors()[0].code == "E0501"
    d3 = Diagnostics()
    assert build_catalogue(program_of([Bcast((1,) * 20, 1)]), d3) is None
    assert d3.errors()[0].code == "E0501"


def test_too_many_message_types_is_E0502() -> None:
    d = Diagnostics()
    assert build_catalogue(program_of([Send(0, (1,) * 40, 1)]), d) is None
    assert d.errors()[0].code == "E0502"


def test_too_many_vehicles_is_E0504_and_bad_addresses_E0505() -> None:
    d = Diagnostics()
    assert check_addresses(list(range(254)), d) and not d.has_errors
    assert not check_addresses(list(range(255)), d)
    assert next(e.code for e in d.errors()) == "E0504"
    d = Diagnostics()
    assert not check_addresses([1, 2, 2, 254], d)
    assert sorted(e.code for e in d.errors()) == ["E0505", "E0505"]


def test_dbc_keeps_nodes_cycle_times_value_tables_and_long_names() -> None:
    import cantools

    db = cantools.database.load_file(str(GOLDEN / "platoon.dbc"))
    assert [n.name for n in db.nodes] == ["PICC_CONTROLLER", "VEHICLE_PLATFORM"]
    assert db.get_message_by_name("PI_BEACON_KIN").cycle_time == 100
    assert db.get_message_by_name("VEH_MOTION").cycle_time == 10
    assert db.get_message_by_name("PI_OFFER_1").cycle_time is None
    target = db.get_message_by_name("CTRL_TARGET")
    assert target.get_signal_by_name("LongitudinalAccelerationTarget_mps2").unit == "m/s^2"
    assert target.get_signal_by_name("Mode").choices[1] == "FollowerHA.MakeSpace"
    assert db.get_message_by_name("PI_OFFER_1").get_signal_by_name("V1_TAG").choices == {
        0: "BOOL", 1: "VID", 2: "CHAN"}
    assert db.get_message_by_name("VEH_MOTION").senders == ["VEHICLE_PLATFORM"]
    assert all(m.is_extended_frame for m in db.messages)
