"""The generated codecs against cantools on the generated DBC, for every
message, with random values and values at the field limits."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from can_harness import platoon
from can_programs import polyadic
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.can import ids
from picc.can.catalogue import Catalogue
from picc.can.codegen import catalogue_of, load_interface, render
from picc.can.dbc import load_dbc
from picc.runtime.values import Chan, Vid

PHYSICAL = ("beacon_kin", "beacon_pose", "veh_motion", "veh_range", "ctrl_target")


def _setup(program, stem, tmp):
    files = render(program, stem)
    path = Path(tmp) / f"{stem}.dbc"
    path.write_text(files[f"{stem}.dbc"])
    return catalogue_of(program), load_interface(program, stem), load_dbc(str(path)), files


@pytest.fixture(scope="module", params=["platoon", "polyadic"])
def setup(request, tmp_path_factory):
    program = platoon() if request.param == "platoon" else polyadic()
    return _setup(program, request.param, tmp_path_factory.mktemp(request.param))


def _raw_values(draw, fields):
    return [draw(st.sampled_from([f.raw_min, f.raw_max]) | st.integers(f.raw_min, f.raw_max))
            for f in fields]


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_raw_fields_agree_with_cantools(setup, data) -> None:
    cat, codec, db, _ = setup
    for m in cat.messages:
        raw = _raw_values(data.draw, m.fields)
        names = [f.name for f in m.fields]
        packed = getattr(codec, f"pack_{m.name.lower()}")(*raw)
        assert len(packed) == m.length
        dbm = db.get_message_by_name(m.name)
        assert dbm.frame_id & ids.FRAME_ID_MASK == m.base_id
        assert dbm.length == m.length and dbm.is_fd == m.fd
        decoded = dbm.decode(packed, decode_choices=False, scaling=False)
        assert decoded == dict(zip(names, raw)), m.name
        encoded = dbm.encode(dict(zip(names, raw)), scaling=False, strict=False)
        assert getattr(codec, f"unpack_{m.name.lower()}")(encoded) == tuple(raw), m.name


def test_field_limits_all_min_and_all_max(setup) -> None:
    cat, codec, db, _ = setup
    for m in cat.messages:
        for pick in (lambda f: f.raw_min, lambda f: f.raw_max):
            raw = [pick(f) for f in m.fields]
            packed = getattr(codec, f"pack_{m.name.lower()}")(*raw)
            dbm = db.get_message_by_name(m.name)
            assert dbm.decode(packed, decode_choices=False, scaling=False) == \
                dict(zip([f.name for f in m.fields], raw))


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_physical_values_agree_with_cantools(setup, data) -> None:
    cat, codec, db, _ = setup
    for m in cat.messages:
        if m.kind not in PHYSICAL:
            continue
        phys = [data.draw(st.sampled_from([f.minimum, f.maximum])
                          | st.floats(f.minimum, f.maximum)) for f in m.fields]
        enc = getattr(codec, f"encode_{m.name.lower()}")(*phys)
        got = db.get_message_by_name(m.name).decode(enc, decode_choices=False)
        for f, x in zip(m.fields, phys):
            assert got[f.name] == pytest.approx(x, abs=f.scale / 2 + 1e-9), (m.name, f.name)
        back = getattr(codec, f"decode_{m.name.lower()}")(
            db.get_message_by_name(m.name).encode(dict(zip([f.name for f in m.fields], phys)),
                                                  strict=False))
        for f, x, y in zip(m.fields, phys, back):
            assert y == pytest.approx(x, abs=f.scale / 2 + 1e-9), (m.name, f.name)


def test_physical_encoders_saturate(setup) -> None:
    _, codec, _, _ = setup
    assert codec.decode_veh_motion(codec.encode_veh_motion(1e6, -1e6, 0.0, 0.0))[:2] == \
        pytest.approx((655.35, -32.768))


values = st.one_of(st.booleans(), st.builds(Vid, st.integers(0, 253)),
                   st.builds(Chan, st.integers(0, 253), st.integers(0, 65535)))
chans = st.builds(Chan, st.integers(0, 253), st.integers(0, 65535))
addrs = st.integers(0, 253)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), src=addrs, dst=addrs, seq=st.integers(0, 15), chan=chans)
def test_pi_frames_round_trip_and_cantools_reads_them(setup, data, src, dst, seq, chan) -> None:
    cat, codec, db, _ = setup
    for m in cat.messages:
        if m.kind == "offer":
            vals = tuple(data.draw(values) for _ in range(m.arity))
            can_id, payload = codec.encode_offer(src, dst, seq, chan, vals)
            assert codec.decode_frame(can_id, payload) == ("offer", src, dst, seq, (chan, vals))
            sig = db.get_message_by_frame_id(can_id).decode(payload, decode_choices=False)
            assert (sig["CHAN_OWNER"], sig["CHAN_SERIAL"]) == tuple(chan)
            for i, v in enumerate(vals, 1):
                tag = 0 if isinstance(v, bool) else 1 if isinstance(v, Vid) else 2
                assert sig[f"V{i}_TAG"] == tag
        elif m.kind == "bcast":
            vals = tuple(data.draw(values) for _ in range(m.arity))
            can_id, payload = codec.encode_bcast(src, seq, vals)
            assert codec.decode_frame(can_id, payload) == ("bcast", src, 0xFF, seq, vals)
    can_id, payload = codec.encode_taken(src, dst, seq, 12345)
    assert codec.decode_frame(can_id, payload) == ("taken", src, dst, seq, 12345)
    can_id, payload = codec.encode_ack(src, dst, seq)
    assert codec.decode_frame(can_id, payload) == ("ack", src, dst, seq, None)


def test_every_single_bit_error_is_caught(setup) -> None:
    _, codec, _, _ = setup
    can_id, payload = codec.encode_offer(3, 4, 5, Chan(3, 77), (Vid(9),) * codec_arity(codec))
    for bit in range(len(payload) * 8):
        bad = bytearray(payload)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(codec.DecodeError) as e:
            codec.decode_frame(can_id, bytes(bad))
        assert e.value.reason in ("crc", "field")


def codec_arity(codec) -> int:
    return min(int(n.rsplit("_", 1)[1]) for n in codec.MESSAGES if n.startswith("PI_OFFER_"))


def test_bad_frames_are_classified(setup) -> None:
    _, codec, _, _ = setup
    can_id, payload = codec.encode_ack(1, 2, 3)
    for bad_id in (0x1F000000, can_id ^ (1 << 26), 0x12345678):
        with pytest.raises(codec.DecodeError) as e:
            codec.decode_frame(bad_id, payload)
        assert e.value.reason == "unknown_id"
    with pytest.raises(codec.DecodeError) as e:
        codec.decode_frame(can_id, payload + b"\0")
    assert e.value.reason == "length"
    # a well-formed CRC over a malformed value (type tag 3)
    cid, data = codec.encode_bcast(1, 0, (True,) * min(
        int(n.rsplit("_", 1)[1]) for n in codec.MESSAGES if n.startswith("PI_BCAST_")))
    body = int.from_bytes(data, "little") | 3 << 12
    forged = codec._seal(cid, body, len(data))
    with pytest.raises(codec.DecodeError) as e:
        codec.decode_frame(cid, forged)
    assert e.value.reason == "field"


def test_generated_module_passes_ruff_and_mypy(setup, tmp_path) -> None:
    _, _, _, files = setup
    path = tmp_path / "can_interface.py"
    path.write_text(files["can_interface.py"])
    root = Path(__file__).resolve().parents[2]
    ruff = subprocess.run([sys.executable, "-m", "ruff", "check", "--config",
                           str(root / "pyproject.toml"), str(path)],
                          capture_output=True, text=True, check=False)
    assert ruff.returncode == 0, ruff.stdout + ruff.stderr
    mypy = subprocess.run([sys.executable, "-m", "mypy", "--no-error-summary",
                           "--ignore-missing-imports", str(path)],
                          capture_output=True, text=True, cwd=root, check=False)
    assert mypy.returncode == 0, mypy.stdout + mypy.stderr


def test_generated_module_imports_only_runtime_and_stdlib(setup) -> None:
    _, _, _, files = setup
    imports = [line for line in files["can_interface.py"].splitlines()
               if line.startswith(("import ", "from "))]
    assert imports and all(line.startswith(("from __future__", "from picc.runtime"))
                           for line in imports), imports


def test_catalogue_types(setup) -> None:
    cat: Catalogue = setup[0]
    assert all(m.length in (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
               for m in cat.messages)
    assert all(m.bits_used <= m.length * 8 for m in cat.messages)
