"""How fast is picc's CAN layer, and how loaded is the bus?

1. Frames per second through the simulated-time bus (wall clock): 9 nodes,
   every frame a PI_OFFER_1 or a beacon half, queued, arbitrated, delivered to
   the 8 other nodes, received.
2. Encode and decode time per frame, the generated ``can_interface`` codec
   against cantools on the generated DBC, for every message of the example
   spec (raw fields: ``pack_<m>``/``unpack_<m>`` vs ``Message.encode/decode``
   with ``scaling=False``; physical values for the scaled messages), and the
   π-level ``encode_offer``/``decode_frame`` the endpoint uses.  The ratio
   cantools / generated is the figure.  Also the floor of a round trip in
   Python: two calls of functions that do nothing, and a bare precompiled
   ``struct`` pack+unpack, against cantools' round trip of the same message.
3. Bus load for the paper's nine-vehicle scenario (a five-vehicle platoon,
   four joiners: ``docs/sources.md``, "The paper's experiments") at 500 kbit/s:
   nine vehicles beaconing at 10 Hz (two 8-byte frames each) plus the π
   traffic of the four joins, run by ``picc.runtime`` over the simulated bus.
   Assumptions: all beacons of a period are queued at the same instant (the
   worst case for queueing), control period 50 ms, no frame loss, every
   vehicle in radio range, the low level scripted as in the runtime's tests.
   Also the load with beacons at 100 Hz (the paper broadcasts positions every
   10 ms simulation step).

Each codec time is the median of several batches, in CPU time.

    .venv/bin/python bench/bench_can.py
    .venv/bin/python bench/bench_can.py --runs 7 --frames 50000
"""

from __future__ import annotations

import argparse
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import can

from picc.can.catalogue import Catalogue
from picc.can.codegen import catalogue_of, load_interface, render
from picc.can.dbc import load_dbc
from picc.can.frames import frame_bits, worst_case_bits
from picc.can.simbus import SimBus
from picc.diagnostics import Diagnostics
from picc.driver import check_file
from picc.lower import lower
from picc.runtime import StaticObservations, Vehicle, Vid
from picc.runtime.values import Chan

SPEC = Path(__file__).resolve().parent.parent / "examples/platoon/platoon.pi"
PHYSICAL = ("beacon_kin", "beacon_pose", "veh_motion", "veh_range", "ctrl_target")


def program():
    checked = check_file(str(SPEC))
    return lower(checked.program, Diagnostics())


def per_call(fn, n: int, runs: int, *args, **kwargs) -> float:
    """Median CPU seconds per call of ``fn(*args, **kwargs)`` over ``runs`` batches
    of ``n`` (CPU time: on a shared machine a wall-clock batch also counts the
    time other work held the CPU)."""
    times = []
    for _ in range(runs):
        t0 = time.process_time()
        for _ in range(n):
            fn(*args, **kwargs)
        times.append((time.process_time() - t0) / n)
    return statistics.median(times)


# ------------------------------------------------------------------ 1. bus
def bus_throughput(codec, frames: int, runs: int) -> float:
    rates = []
    for _ in range(runs):
        bus = SimBus(500_000)
        nodes = [bus.channel(a) for a in range(1, 10)]
        msgs = []
        for k in range(frames):
            a = 1 + k % 9
            if k % 3:
                can_id, data = codec.encode_offer(a, 1 + (a % 9), k & 15, Chan(a, k & 0xFFFF),
                                                  (Vid(a),))
            else:
                can_id, data = codec.encode_beacon(a, k * 1e-4, 100.0, 0.0, 0.0, 25.0, 0.0,
                                                   4.5, 0, None)[0]
            msgs.append((nodes[a - 1], can.Message(timestamp=k * 2.8e-4, arbitration_id=can_id,
                                                   is_extended_id=True, data=data)))
        t0 = time.perf_counter()
        for node, m in msgs:
            node.send(m)
        bus.advance(frames * 2.8e-4 + 1.0)
        got = 0
        for node in nodes:
            while node.recv(0) is not None:
                got += 1
        rates.append(frames / (time.perf_counter() - t0))
        assert got == frames * 8
        bus.close()
    return statistics.median(rates)


# ------------------------------------------------------------------ 2. codecs
def codec_times(cat: Catalogue, codec, db, runs: int, n: int) -> list[tuple[str, float, float,
                                                                               float, float]]:
    rows = []
    for m in cat.messages:
        dbm = db.get_message_by_name(m.name)
        raw = [(f.raw_min + f.raw_max) // 3 for f in m.fields]
        sig = dict(zip([f.name for f in m.fields], raw))
        pack = getattr(codec, f"pack_{m.name.lower()}")
        unpack = getattr(codec, f"unpack_{m.name.lower()}")
        data = pack(*raw)
        assert dbm.decode(data, decode_choices=False, scaling=False) == sig
        g_enc = per_call(pack, n, runs, *raw)
        g_dec = per_call(unpack, n, runs, data)
        c_enc = per_call(dbm.encode, n, runs, sig, scaling=False, strict=False)
        c_dec = per_call(dbm.decode, n, runs, data, decode_choices=False, scaling=False)
        rows.append((m.name, g_enc, c_enc, g_dec, c_dec))
        if m.kind in PHYSICAL:
            phys = [f.minimum + (f.maximum - f.minimum) / 3 for f in m.fields]
            psig = dict(zip([f.name for f in m.fields], phys))
            enc = getattr(codec, f"encode_{m.name.lower()}")
            dec = getattr(codec, f"decode_{m.name.lower()}")
            pdata = enc(*phys)
            rows.append((m.name + " (phys)",
                         per_call(enc, n, runs, *phys),
                         per_call(dbm.encode, n, runs, psig, strict=False),
                         per_call(dec, n, runs, pdata),
                         per_call(dbm.decode, n, runs, pdata, decode_choices=False)))
    return rows


def round_trips(cat: Catalogue, codec, db, runs: int, n: int) -> list[tuple[str, float, float]]:
    """Per message: seconds for ``unpack(pack(raw))`` (``decode(encode(phys))``
    for the scaled messages, and the π level ``decode_frame(encode_offer(...))``
    with its CRC) against cantools' ``decode(encode(...))`` of the same values."""
    rows = []
    for m in cat.messages:
        dbm = db.get_message_by_name(m.name)
        raw = [(f.raw_min + f.raw_max) // 3 for f in m.fields]
        sig = dict(zip([f.name for f in m.fields], raw))
        pack = getattr(codec, f"pack_{m.name.lower()}")
        unpack = getattr(codec, f"unpack_{m.name.lower()}")
        assert dict(zip(sig, unpack(pack(*raw)))) == sig
        rows.append((m.name, per_call(_trip, n, runs, pack, unpack, raw),
                     per_call(_trip_cantools, n, runs, dbm, sig, False)))
        if m.kind in PHYSICAL:
            phys = [f.minimum + (f.maximum - f.minimum) / 3 for f in m.fields]
            psig = dict(zip([f.name for f in m.fields], phys))
            enc = getattr(codec, f"encode_{m.name.lower()}")
            dec = getattr(codec, f"decode_{m.name.lower()}")
            rows.append((m.name + " (phys)", per_call(_trip, n, runs, enc, dec, phys),
                         per_call(_trip_cantools, n, runs, dbm, psig, True)))
    dbm = db.get_message_by_name("PI_OFFER_1")
    _, data = codec.encode_offer(2, 3, 1, Chan(3, 1), (Vid(2),))
    sig = dbm.decode(data, decode_choices=False, scaling=False)
    rows.append(("PI_OFFER_1 (π level, CRC)",
                 per_call(_trip_pi, n, runs, codec, (2, 3, 1, Chan(3, 1), (Vid(2),))),
                 per_call(_trip_cantools, n, runs, dbm, sig, False)))
    return rows


def floors(cat: Catalogue, db, runs: int, n: int) -> list[tuple[str, float, float, float]]:
    """Per message: the least a round trip in Python can cost, against cantools'
    round trip of the same values: two calls of functions with the generated
    codec's signatures that do nothing (return constants), and a bare
    precompiled ``struct`` pack and unpack of the frame's bytes as one integer
    (the C-level work with no field arithmetic).  Returns (name, two empty
    calls, struct round trip, cantools round trip)."""
    rows = []
    for m in cat.messages:
        dbm = db.get_message_by_name(m.name)
        raw = [(f.raw_min + f.raw_max) // 3 for f in m.fields]
        sig = dict(zip([f.name for f in m.fields], raw))
        data = bytes(dbm.length)
        out = tuple(raw)
        names = ", ".join(f"a{k}" for k in range(len(raw)))
        ns: dict[str, object] = {"DATA": data, "OUT": out}
        # functions of the generated signatures (fixed arity, as pack_ has): the
        # source is made of argument names a0, a1, ... only
        exec(f"def enc({names}):\n    return DATA\ndef dec(data):\n    return OUT\n",  # noqa: S102
             ns)
        st = struct.Struct("<" + {1: "B", 2: "H", 4: "I", 8: "Q"}.get(dbm.length,
                                                                      f"{dbm.length}s"))
        value = int.from_bytes(bytes(range(1, dbm.length + 1)), "little") \
            if dbm.length in (1, 2, 4, 8) else data
        rows.append((m.name, per_call(_trip, n, runs, ns["enc"], ns["dec"], raw),
                     per_call(_trip_struct, n, runs, st, value),
                     per_call(_trip_cantools, n, runs, dbm, sig, False)))
    return rows


def _trip_struct(st, value):
    return st.unpack(st.pack(value))


def _trip(encode, decode, values):
    return decode(encode(*values))


def _trip_pi(codec, args):
    return codec.decode_frame(*codec.encode_offer(*args))


def _trip_cantools(dbm, sig, scaling: bool):
    return dbm.decode(dbm.encode(sig, scaling=scaling, strict=False), decode_choices=False,
                      scaling=scaling)


# ------------------------------------------------------------------ 3. scenario
def nine_vehicle_load(prog, codec, beacon_hz: float, sim_s: float) -> tuple[object, bool, float]:
    period = 0.05
    bus = SimBus(500_000, window_s=0.1)
    eps = {a: bus.endpoint(a, codec) for a in range(1, 10)}
    vehicles = [Vehicle(prog, 1, "Leader", eps[1], trace=False)]
    vehicles += [Vehicle(prog, a, "Follower", eps[a], leader=Vid(a - 1), trace=False)
                 for a in range(2, 6)]
    vehicles += [Vehicle(prog, a, "Joiner", eps[a], trace=False) for a in range(6, 10)]
    choice = {6: 2, 7: 3, 8: 4, 9: 5}            # joiner -> the follower it merges ahead of
    obs = {v.address: StaticObservations({"dist_x": 30.0, "dist_y": 3.5}) for v in vehicles}
    beacon_every = 1.0 / beacon_hz
    next_beacon = 0.0
    done_at = None
    t = 0.0
    k = 0
    while t < sim_s:
        k += 1
        t = k * period
        # beacons between control periods, at their own rate
        while next_beacon <= t:
            for a, ep in eps.items():
                ep.send_beacon(next_beacon, 100.0 * a, 0.0, 0.0, 25.0, 0.0, 4.5, 0, None)
            next_beacon += beacon_every
        bus.advance(t)
        for v in vehicles:
            o = obs[v.address]
            if v.mode in ("InitiateJoin", "MakeSpace"):
                o.set("dist_x", value=10.1)
            elif v.mode == "Merge":
                o.set("dist_y", value=0.05)
            out = v.step(t, o)
            for r in out.requests:
                v.answer(r.token, (r.args[0] == Vid(choice.get(v.address, -1)),))
        if done_at is None and all(v.role == "Follower" for v in vehicles[5:]):
            done_at = t
    bus.advance(t + 1.0)
    stats = bus.stats()
    bus.close()
    return stats, done_at is not None, done_at or float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--calls", type=int, default=2000)
    args = ap.parse_args()
    prog = program()
    cat = catalogue_of(prog)
    codec = load_interface(prog, "platoon")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "platoon.dbc"
        path.write_text(render(prog, "platoon")["platoon.dbc"])
        db = load_dbc(str(path))

    print("1. simulated bus throughput (wall clock, 9 nodes, each frame delivered to 8)")
    rate = bus_throughput(codec, args.frames, args.runs)
    print(f"   {rate:,.0f} frames/s  ({rate * 8:,.0f} deliveries/s)  median of {args.runs}")

    print("\n2. codec time per frame [µs]: generated vs cantools (median of "
          f"{args.runs} x {args.calls} calls)")
    print(f"   {'message':<26}{'enc gen':>9}{'enc ctl':>9}{'ratio':>7}"
          f"{'dec gen':>9}{'dec ctl':>9}{'ratio':>7}")
    rows = codec_times(cat, codec, db, args.runs, args.calls)
    for name, ge, ce, gd, cd in rows:
        print(f"   {name:<26}{ge * 1e6:9.2f}{ce * 1e6:9.2f}{ce / ge:7.1f}"
              f"{gd * 1e6:9.2f}{cd * 1e6:9.2f}{cd / gd:7.1f}")
    enc_ratio = statistics.median(r[2] / r[1] for r in rows)
    dec_ratio = statistics.median(r[4] / r[3] for r in rows)
    print(f"   median ratio over messages: encode {enc_ratio:.1f}x, decode {dec_ratio:.1f}x")
    trips = round_trips(cat, codec, db, args.runs, args.calls)
    print("\n   round trip (encode, then decode the bytes) [µs], same messages, same values:")
    print(f"   {'message':<26}{'generated':>10}{'cantools':>10}{'ratio':>7}")
    for name, g, c in trips:
        print(f"   {name:<26}{g * 1e6:10.2f}{c * 1e6:10.2f}{c / g:7.1f}")
    rt = [c / g for _, g, c in trips]
    print(f"   round-trip ratio cantools / generated: median {statistics.median(rt):.1f}x, "
          f"lowest {min(rt):.1f}x (target >= 30x: "
          f"{'met' if statistics.median(rt) >= 30 else 'NOT met'} on the median, "
          f"{'met' if min(rt) >= 30 else 'NOT met'} on every message)")
    print("\n   the floor of a round trip in Python [µs]: two calls that do nothing, a bare")
    print("   struct pack+unpack of the frame as one integer, cantools' round trip, and the")
    print("   best ratio any Python codec could reach (cantools / two empty calls):")
    print(f"   {'message':<26}{'2 calls':>9}{'struct':>9}{'cantools':>10}{'best':>7}")
    fl = floors(cat, db, args.runs, args.calls)
    for name, e, st, c in fl:
        print(f"   {name:<26}{e * 1e6:9.3f}{st * 1e6:9.3f}{c * 1e6:10.2f}{c / e:7.1f}")
    best = [c / e for _, e, _, c in fl]
    print(f"   best possible ratio: median {statistics.median(best):.1f}x, range "
          f"{min(best):.1f}-{max(best):.1f}x; a 30x round trip needs "
          f"{statistics.median(c for *_, c in fl) / 30 * 1e6:.3f} µs (median), two empty "
          f"calls take {statistics.median(e for _, e, _, _ in fl) * 1e6:.3f} µs")
    can_id, data = codec.encode_offer(2, 3, 1, Chan(3, 1), (Vid(2),))
    off_enc = per_call(codec.encode_offer, args.calls, args.runs, 2, 3, 1, Chan(3, 1), (Vid(2),))
    off_dec = per_call(codec.decode_frame, args.calls, args.runs, can_id, data)
    dbm = db.get_message_by_name("PI_OFFER_1")
    ct_dec = per_call(dbm.decode, args.calls, args.runs, data, decode_choices=False,
                      scaling=False)
    print(f"   π level (with CRC-8 and value checks): encode_offer {off_enc * 1e6:.2f} µs, "
          f"decode_frame {off_dec * 1e6:.2f} µs (cantools decode {ct_dec * 1e6:.2f} µs, "
          f"ratio {ct_dec / off_dec:.1f}x)")

    print("\n3. bus load, nine vehicles (5-vehicle platoon + 4 joiners) at 500 kbit/s")
    kin = frame_bits(codec.encode_beacon(5, 1.0, 500.0, 0.0, 0.0, 25.0, 0.0, 4.5, 0, None)[0][0],
                     codec.encode_beacon(5, 1.0, 500.0, 0.0, 0.0, 25.0, 0.0, 4.5, 0, None)[0][1])
    print(f"   a beacon frame: {kin.total} bits here, {worst_case_bits(8)} worst case; "
          f"analytic beacon load at 10 Hz: 9 x 2 x 10 x {worst_case_bits(8)} / 500k = "
          f"{9 * 2 * 10 * worst_case_bits(8) / 5e5:.1%} (worst-case stuffing)")
    for hz in (10.0, 100.0):
        stats, ok, done = nine_vehicle_load(prog, codec, hz, 20.0)
        print(f"   beacons {hz:>5.0f} Hz + 4 joins: load {stats.load:.2%} over "
              f"{stats.duration_s:.1f} s, busiest 100 ms window {stats.max_window_load:.2%}, "
              f"{stats.frames} frames, latency median {stats.latency_median_s * 1e3:.2f} ms "
              f"max {stats.latency_max_s * 1e3:.2f} ms; joins complete: {ok}"
              + (f" at {done:.2f} s" if ok else ""))
    stats, _, _ = nine_vehicle_load(prog, codec, 1e-9, 20.0)
    print(f"   4 joins alone (no beacons): {stats.frames} frames, {stats.bits} bits, "
          f"busiest window {stats.max_window_load:.3%}")


if __name__ == "__main__":
    main()
