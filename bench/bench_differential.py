"""picc against SPIN on many generated specs: ``python bench/bench_differential.py
[--specs N] [--seed S] [--jobs J] [--cc auto|gcc|tcc] [--results FILE]``.

Draws N small random well-formed specs, instances and faults
(``picc.verify.gen``, timeouts and ``--faults loss,crash`` included; seeds
S .. S+N-1), verifies each with picc and with SPIN property by property
(``picc.verify.differential``: a pan of its own per spec, a pan run per
property, SPIN's trail matched against picc's model on every violation) in
J worker processes, and prints how many agreed, how many were skipped and
why (a state space over the caps, the export's bounds), every disagreement
with its seed and spec, and where the CPU went (picc, building pan, pan's
runs, trails: medians per spec and totals).  Exit 1 if any disagreed.

``--results FILE`` appends one JSON line per spec as it is done; run the
same command again and it goes on from where it stopped (the file's first
line records the revision and settings it holds results of, and a file of
another configuration is refused).  ``--cc auto`` compiles pan with tcc when
it is installed (a small model's pan in about 0.02 s of CPU against gcc -O0's
0.8 s, most of a spec's cost), else with gcc -O0.
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from picc.diagnostics import Diagnostics
from picc.verify.differential import compare_batch
from picc.verify.explore import Options
from picc.verify.gen import RandomChooser, generate
from picc.verify.instance import parse_instance
from picc.verify.run import load_table
from picc.verify.spin import available

PHASES = ("picc", "build", "pan", "trail")
_ARGS: argparse.Namespace | None = None


def _one(seed: int) -> dict[str, Any]:
    """A worker's job: seed ``seed``'s spec drawn and compared in a
    directory of its own; the result as one JSON-able record."""
    assert _ARGS is not None
    g = generate(RandomChooser(seed))
    label = g.instance + (f" --faults {','.join(sorted(g.faults))}" if g.faults else "")
    rec: dict[str, Any] = {"seed": seed, "instance": label, "features": sorted(g.features)}
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"g{seed}.pi")
        with open(path, "w", encoding="utf-8") as f:
            f.write(g.text)
        table, _ = load_table(path, Diagnostics())
        if table is None:
            return rec | {"status": "ill-formed", "text": g.text}
        (oc,) = compare_batch([(path, table, parse_instance(g.instance), g.faults)],
                              os.path.join(d, "pan"), timeout=_ARGS.timeout,
                              options=Options(max_states=5000), memlim_mb=256,
                              cpu_s=_ARGS.cpu, cc=_ARGS.cc)
    rec["cpu"] = {k: round(v, 4) for k, v in oc.cpu.items()}
    rec["verdicts"] = oc.picc
    if oc.mismatches:
        return rec | {"status": "disagree", "text": g.text, "mismatches": [
            f"{m.prop}: picc {m.picc}, SPIN {m.spin or 'no error'} {m.detail[:300]}"
            for m in oc.mismatches]}
    if oc.skipped:
        return rec | {"status": "skipped", "reason": oc.skipped}
    return rec | {"status": "agree"}


def _init(args: argparse.Namespace) -> None:
    global _ARGS
    _ARGS = args


def _config(args: argparse.Namespace) -> dict[str, Any]:
    """What a results file's records depend on: the revision (and whether
    the work tree had changes), the compiler and the caps."""
    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True,
                                  check=False).stdout.strip()
        except OSError:
            return ""
    dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    return {"revision": git("rev-parse", "--short", "HEAD") + ("+changes" if dirty else ""),
            "cc": args.cc, "cpu": args.cpu, "timeout": args.timeout, "max_states": 5000,
            "memlim_mb": 256}


def _load(path: str, config: dict[str, Any]) -> dict[int, dict[str, Any]] | str:
    """The records of ``path`` by seed, or why they cannot be used."""
    if not os.path.exists(path):
        return {}
    with open(path, encoding="utf-8") as f:
        lines = [json.loads(line) for line in f if line.strip()]
    if not lines:
        return {}
    if lines[0].get("config") != config:
        return (f"{path} holds results of another configuration ({lines[0].get('config')}, "
                f"this run: {config}); remove it or name another file")
    return {r["seed"]: r for r in lines[1:]}


def _reason(text: str) -> str:
    """A skip's reason with its figures left out, so that reasons count."""
    return re.sub(r"\d+", "N", text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--specs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds per pan run")
    ap.add_argument("--cpu", type=int, default=2, help="CPU seconds per pan run")
    ap.add_argument("--cc", choices=("auto", "gcc", "tcc"), default="auto",
                    help="the compiler of pan (auto: tcc when installed, else gcc -O0)")
    ap.add_argument("--results", help="JSON lines, one per spec; an existing file is resumed")
    args = ap.parse_args()
    if not available():
        print("spin or gcc is not installed")
        return 2
    if args.cc == "auto":
        args.cc = "tcc" if shutil.which("tcc") else "gcc"
    elif not shutil.which(args.cc):
        ap.error(f"{args.cc} is not installed")
    if args.specs < 1 or args.jobs < 1:
        ap.error("--specs and --jobs must be at least 1")
    _init(args)
    config = _config(args)
    seeds = range(args.seed, args.seed + args.specs)
    records: dict[int, dict[str, Any]] = {}
    out = None
    if args.results:
        loaded = _load(args.results, config)
        if isinstance(loaded, str):
            print(f"error: {loaded}", file=sys.stderr)
            return 2
        records = {s: r for s, r in loaded.items() if s in seeds}
        out = open(args.results, "a", encoding="utf-8")  # noqa: SIM115 (closed below)
        if not loaded:
            out.write(json.dumps({"config": config}) + "\n")
    todo = [s for s in seeds if s not in records]
    print(f"seeds {seeds.start}..{seeds.stop - 1}: {len(records)} from {args.results}, "
          f"{len(todo)} to run; pan compiled with {args.cc}; revision {config['revision']}",
          flush=True)
    t0 = time.perf_counter()
    counts: collections.Counter[str] = collections.Counter(r["status"] for r in records.values())

    def record(rec: dict[str, Any]) -> None:
        records[rec["seed"]] = rec
        counts[rec["status"]] += 1
        if out is not None:
            out.write(json.dumps(rec) + "\n")
            out.flush()
        if rec["status"] in ("disagree", "ill-formed"):
            print(f"  {rec['status'].upper()} seed {rec['seed']} ({rec['instance']}): "
                  + "; ".join(rec.get("mismatches", [])), flush=True)
        done = len(records)
        if done % 100 == 0 or done == args.specs:
            print(f"  {done} specs: {counts['agree']} agree, {counts['skipped']} skipped, "
                  f"{counts['disagree']} disagree ({time.perf_counter() - t0:.0f} s)", flush=True)

    try:
        if args.jobs > 1:
            with multiprocessing.Pool(args.jobs, initializer=_init, initargs=(args,)) as pool:
                for rec in pool.imap_unordered(_one, todo, chunksize=2):
                    record(rec)
        else:
            for s in todo:
                record(_one(s))
    finally:
        if out is not None:
            out.close()
    return report(args, records, time.perf_counter() - t0, len(todo))


def report(args: argparse.Namespace, records: dict[int, dict[str, Any]], wall: float,
           ran: int) -> int:
    recs = [records[s] for s in sorted(records)]
    by = collections.Counter(r["status"] for r in recs)
    print(f"\n{len(recs)} generated specs (seeds {args.seed}..{args.seed + args.specs - 1}; "
          f"{ran} run now in {wall:.0f} s wall): {by['agree']} agree on every property, "
          f"{by['skipped']} skipped, {by['disagree']} disagree"
          + (f", {by['ill-formed']} ill-formed (a generator bug)" if by["ill-formed"] else ""))
    reasons = collections.Counter(_reason(r["reason"]) for r in recs if r["status"] == "skipped")
    for reason, n in reasons.most_common():
        print(f"  skipped {n:4d}: {reason}")
    features = collections.Counter(f for r in recs for f in r["features"])
    print("features: " + ", ".join(f"{k} {v}" for k, v in sorted(features.items())))
    props = collections.Counter(f"{p} {'holds' if h else 'fails'}" for r in recs
                                if r["status"] == "agree" for p, h in r["verdicts"].items())
    print("verdicts compared: " + ", ".join(f"{k} {v}" for k, v in sorted(props.items())))
    timed = [r["cpu"] for r in recs if "cpu" in r]
    if timed:
        total = {p: sum(c.get(p, 0.0) for c in timed) for p in PHASES}
        whole = sum(total.values()) or 1.0
        print(f"CPU per spec ({len(timed)} specs, pan compiled with {args.cc}): "
              + ", ".join(f"{p} median {statistics.median(c.get(p, 0.0) for c in timed):.3f} s"
                          f" (total {total[p]:.0f} s, {100 * total[p] / whole:.0f} %)"
                          for p in PHASES))
    bad = [r for r in recs if r["status"] in ("disagree", "ill-formed")]
    for r in bad:
        print(f"\n{r['status'].upper()} seed {r['seed']}, instance {r['instance']!r}:\n{r['text']}")
        for m in r.get("mismatches", []):
            print(f"  {m}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
