"""SPIN agrees with picc, property by property: for every spec of the
verifier's corpus the exported Promela model is checked by SPIN (``spin -a``,
gcc -O0, one ``pan`` run per property: a deadlock is SPIN's invalid end state,
exclusive_cooperation and no_orphan_message are the model's assertions for
that property alone), and each verdict is picc's.  On a violation, SPIN's
trail is replayed (``spin -t``) and must be a path of picc's model that ends
where the property fails (:mod:`picc.verify.trail`)."""

from __future__ import annotations

import glob
import os

import pytest

from picc.verify.differential import compare_batch
from picc.verify.instance import assume_never, parse_instance
from picc.verify.model import Model
from picc.verify.promela import export_promela
from picc.verify.spin import available, check_properties
from picc.verify.trail import accepts_trail, trail_semantics

from .helpers import LOCKED, PLATOON, ROOT, SPECS, spec, table, verify

ROBUST = os.path.join(ROOT, "examples", "platoon", "robust.pi")

pytestmark = pytest.mark.skipif(not available(), reason="spin or gcc is not installed "
                                "(.ci/run installs Debian's spin package)")

SAFETY = ["no_deadlock", "exclusive_cooperation", "no_orphan_message"]
CORPUS = [
    (spec("handshake"), "Leader, Follower"),
    (spec("handshake"), "Leader, Follower x2"),
    (spec("crossed"), "Leader"),
    (spec("server"), "Leader"),
    (spec("loop"), "Leader, Follower x2"),
    (spec("dropped"), "Leader"),
    (spec("signals"), "Leader"),
    (spec("lockorder"), "Leader"),
    (spec("race"), "Leader"),
    (spec("gated"), "Leader"),
    # the export's two old defects: a lock released and the committed count
    # decremented in two statements; end labels only on point-to-point inputs
    (spec("lockcommit"), "Leader"),
    (spec("bserver"), "Leader, Follower"),
    (spec("bserver"), "Leader, Follower x2"),
    (spec("sigserver"), "Leader"),
    # disagreement classes the differential tests found
    (spec("arity"), "Leader"),
    (spec("linger"), "Leader"),
    (spec("choose"), "Leader"),
    (spec("startchoice"), "Leader, Follower"),       # a choice waits for the start-up's end
    (spec("bpeer"), "Leader, Follower"),             # a broadcast is no offer (see TIMED)
    # a broadcast is delivered in one step: the listener that goes on to
    # another broadcast input is ready at once, each listener takes one copy,
    # and a broadcast input as a branch of a choice commits the choice
    (spec("relisten"), "Leader, Follower x2"),
    (spec("bcopies"), "Leader, Follower x2"),
    (spec("bchoice"), "Leader, Follower"),
    (spec("bchoice"), "Leader, Follower x2"),
    (spec("bfirst"), "Leader, Follower"),
    (spec("routing"), "Leader, Follower"),           # an output goes to the sender's peer
    (spec("loopwait"), "Leader"),                    # --no-por: an inert loop stutters
    (PLATOON, "Leader, Follower, Joiner"),
    (PLATOON, "Leader, Follower x2, Joiner@2 x2"),
    (LOCKED, "Leader, Follower, Joiner"),
]


def test_corpus_covers_every_spec() -> None:
    named = {os.path.basename(p) for p, _ in CORPUS}
    assert {os.path.basename(p) for p in glob.glob(os.path.join(SPECS, "*.pi"))} <= named


def compare(path: str, instance: str, workdir: str, faults: frozenset[str] = frozenset(),
            props: list[str] = SAFETY) -> None:
    report = verify(path, instance, only=props, faults=faults)
    picc = {v.name: v.holds for v in report.verdicts}
    t = table(path)
    inst = parse_instance(instance)
    spin = check_properties(export_promela(t, inst, faults=faults), workdir, props, timeout=120)
    for name in props:
        r = spin[name]
        assert r.kind not in ("out of memory", "timeout", "depth limit"), (name, r.output[-1500:])
        assert r.errors >= 0, r.output[-1500:]
        assert (r.errors == 0) == picc[name], (
            f"{name}: picc {'holds' if picc[name] else 'fails'}, SPIN {r.kind or 'no error'}\n"
            + r.output[-1500:])
        if r.errors:
            if name == "no_deadlock":
                assert r.kind == "invalid end state"
            elif name != "no_stuck_thread":
                assert r.kind == "assertion"
            check = accepts_trail(trail_semantics(Model(t), inst, faults=faults), r.events, name)
            assert check.accepted, (name, check.reason, r.events)


@pytest.mark.parametrize("path,instance", CORPUS,
                         ids=[f"{os.path.basename(p)}[{i}]" for p, i in CORPUS])
def test_spin_agrees_per_property(path: str, instance: str, tmp_path: object) -> None:
    compare(path, instance, str(tmp_path))


# timeouts and faults: every property, no_stuck_thread included
STUCK = SAFETY + ["no_stuck_thread"]
TIMED = [
    (spec("timed/handshake_timed"), "Leader, Follower x2", ""),
    (spec("timed/handshake_timed"), "Leader, Follower x2", "loss"),
    (spec("handshake"), "Leader, Follower", "loss"),
    (spec("timed/giveup"), "Leader, Follower", ""),
    (spec("timed/giveup"), "Leader, Follower", "loss"),
    (spec("timed/delay"), "Leader", ""),
    (spec("timed/hostile"), "Leader, Follower", ""),
    (spec("lockcommit"), "Leader", "loss"),
    (PLATOON, "Leader, Follower, Joiner", "loss"),
    # crash: a vehicle stops for good at any step
    (spec("handshake"), "Leader, Follower", "crash"),           # the partner waits for ever
    (spec("handshake"), "Leader, Follower", "loss,crash"),
    (spec("timed/handshake_timed"), "Leader, Follower", "crash"),  # every wait times out
    (spec("timed/handshake_timed"), "Leader, Follower", "loss,crash"),
    (spec("timed/giveup"), "Leader, Follower", "crash"),
    (spec("timed/hostile"), "Leader, Follower", "crash"),
    (spec("lockcommit"), "Leader", "loss,crash"),
    (spec("bserver"), "Leader, Follower", "crash"),
    (spec("signals"), "Leader", "crash"),                       # an automaton stops too
    # timed replication: a copy at a time
    (spec("timed/beacon"), "Leader, Follower", ""),
    (spec("timed/beacon"), "Leader, Follower", "loss"),
    (spec("timed/beacon"), "Leader, Follower", "crash"),
    (spec("timed/retry"), "Leader, Follower", ""),
    (spec("timed/retry"), "Leader, Follower", "loss,crash"),
    # disagreement classes of the differential bench: the reduction's look-ahead
    # past a delay; a broadcast that changed the sender's peer table
    (spec("timed/delayed_partner"), "Leader", ""),
    (spec("bpeer"), "Leader, Follower", "loss"),
    (spec("bpeer"), "Leader, Follower", "loss,crash"),
    # a server loop through several definitions (idle at its entry), and the
    # same loop with a way out (not idle)
    (spec("timed/serialserver"), "Leader, Follower x2", ""),
    (spec("timed/serialserver"), "Leader, Follower x2", "loss,crash"),
    (spec("timed/serialescape"), "Leader, Follower x2", ""),
    # an automaton's answer latched for a thread that gave up, and its cure
    (spec("timed/stale_answer"), "Leader", ""),
    (spec("timed/stale_answer_fixed"), "Leader", "loss,crash"),
    (spec("timed/callwait"), "Leader", ""),
    # a session served as its follower leaves (the lock released), and the cure
    # (the lock shut); under crash SPIN's partial-order reduction is off and
    # pan takes some 390 s of CPU on the cure: picc's crash verdict is
    # tests/verify/test_faults.py's
    (spec("timed/open_on_leave"), "Leader, Follower", ""),
    (spec("timed/shut_on_leave"), "Leader, Follower", ""),
    (spec("timed/shut_on_leave"), "Leader, Follower", "loss"),
    # a broadcast input beside a timeout
    (spec("timed/bchoice_timeout"), "Leader, Follower", ""),
    (spec("timed/bchoice_timeout"), "Leader, Follower x2", "loss"),
    (spec("timed/bchoice_timeout"), "Leader, Follower", "loss,crash"),
    (spec("bcopies"), "Leader, Follower", "crash"),
    # a disagreement of --no-por with the default: an inert loop with a delay
    (spec("timed/loopwait_timed"), "Leader", ""),
    (spec("timed/loopwait_timed"), "Leader", "loss,crash"),
    # a timed replication's copy that goes on inert: it runs to its end, and
    # only then does the next copy start (the export ended it there)
    (spec("timed/tailcopy"), "Leader", ""),
    (spec("timed/tailcopy"), "Leader", "crash"),
    (spec("timed/beacon_drive"), "Leader, Follower", ""),
    (spec("timed/beacon_drive"), "Leader, Follower", "loss"),
    # the robust protocol's leave and handover on the instance SPIN finishes
    # in CI time (82 787 SPIN states, 1 132 of picc's; docs/robust.md)
    (ROBUST, "Leader, Follower", ""),
    (ROBUST, "Leader, Follower", "loss"),
]


def test_timed_corpus_covers_every_timed_spec() -> None:
    named = {p for p, _, _ in TIMED}
    assert set(glob.glob(os.path.join(SPECS, "timed", "*.pi"))) <= named
    assert ROBUST in named


@pytest.mark.parametrize("path,instance,faults", TIMED,
                         ids=[f"{os.path.basename(p)}[{i}]{'+' + f if f else ''}"
                              for p, i, f in TIMED])
def test_spin_agrees_on_timed_and_faulty_specs(path: str, instance: str, faults: str,
                                                tmp_path: object) -> None:
    compare(path, instance, str(tmp_path), frozenset(f for f in faults.split(",") if f),
            STUCK)


def test_spin_trail_through_a_crash_is_a_path_of_picc(tmp_path: object) -> None:
    # the follower crashes after the leader's broadcast: SPIN's trail shows
    # the crash, and picc's model accepts it as a path to the deadlock
    path = spec("handshake")
    inst = parse_instance("Leader, Follower")
    faults = frozenset({"crash"})
    t = table(path)
    r = check_properties(export_promela(t, inst, faults=faults), str(tmp_path),
                         ["no_deadlock"], timeout=120)["no_deadlock"]
    assert r.errors == 1 and r.kind == "invalid end state"
    assert any(e.startswith("crash ") for e in r.events), r.events
    sem = trail_semantics(Model(t), inst, faults=faults)
    assert accepts_trail(sem, r.events, "no_deadlock").accepted
    # without the crash fault the same events are no path of the model
    assert not accepts_trail(trail_semantics(Model(t), inst), r.events, "no_deadlock").accepted


# The robust protocol's join through SPIN (docs/robust.md, "SPIN's
# cross-check"): with the joiner's three attempts SPIN does not finish
# `Follower, Joiner` (over 10 million states), so the join is checked with
# the joiner asking once -- robust.pi's last attempt, its timeout, the
# follower's whole session and every abort kept -- and with the follower
# neither leaving nor losing its leader (--assume-never): 5 467 SPIN states.
ASK = "    Joiner         = (new x)(Ask3(x))\n"


def robust_asking_once(tmp_path: object) -> str:
    with open(ROBUST, encoding="utf-8") as f:
        text = f.read()
    assert text.count(ASK) == 1, "robust.pi's Joiner changed: update ASK"
    path = os.path.join(str(tmp_path), "robust_ask1.pi")
    with open(path, "w", encoding="utf-8") as f:
        f.write(text.replace(ASK, ASK.replace("Ask3", "Ask1")))
    return path


def test_spin_agrees_on_a_robust_join(tmp_path: object) -> None:
    # under loss; with crash SPIN needs 1 259 459 states (its partial-order
    # reduction off) and minutes: bench/spin_robust.py, docs/robust.md
    path = robust_asking_once(tmp_path)
    t = table(path)
    inst = assume_never(parse_instance("Follower, Joiner"), t, "leave_wanted,leader_lost")
    (oc,) = compare_batch([(path, t, inst, frozenset({"loss"}))],
                          os.path.join(str(tmp_path), "pan"), timeout=300, memlim_mb=1024)
    assert not oc.skipped and not oc.mismatches, (oc.skipped, oc.mismatches)
    # every property compared, and each holds in both (robust.pi's claim)
    assert set(oc.spin) == set(STUCK)
    assert oc.picc == dict.fromkeys(STUCK, True)
    assert all(r.errors == 0 and r.states > 1000 for r in oc.spin.values())


def test_robust_join_variant_fails_where_it_should(tmp_path: object) -> None:
    # the comparison above can tell: the same join with the joiner's every
    # timeout gone waits for ever under loss, in picc and in SPIN alike
    path = robust_asking_once(tmp_path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    timed = "x(p, id) . Check1(x, p, id) + after(3.0) . GiveUp"
    assert text.count(timed) == 1
    text = text.replace(timed, "x(p, id) . Check1(x, p, id)")
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    t = table(path)
    inst = assume_never(parse_instance("Follower, Joiner"), t, "leave_wanted,leader_lost")
    (oc,) = compare_batch([(path, t, inst, frozenset({"loss"}))],
                          os.path.join(str(tmp_path), "pan"), timeout=300, memlim_mb=1024)
    assert not oc.skipped and not oc.mismatches, (oc.skipped, oc.mismatches)
    assert oc.picc["no_stuck_thread"] is False and oc.spin["no_stuck_thread"].errors > 0
