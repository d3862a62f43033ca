"""picc against SPIN on many generated specs: ``python bench/bench_differential.py
[--specs N] [--seed S] [--batch B] [--jobs J]``.

Draws N small random well-formed specs, instances and faults
(``picc.verify.gen``, timeouts and ``--faults loss,crash`` included; seeds
S .. S+N-1), verifies each with picc and with SPIN property by
property (``picc.verify.differential``: one pan per batch of B specs, a pan
run per property and spec, SPIN's trail matched against picc's model on
every violation) and prints how many agreed, how many were skipped (state
space over the caps) and every disagreement with its seed and spec.
Exit 1 if any disagreed.
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from picc.diagnostics import Diagnostics
from picc.verify.differential import Item, Mismatch, Outcome, channels_needed, compare_batch
from picc.verify.explore import Options
from picc.verify.gen import RandomChooser, generate
from picc.verify.instance import parse_instance
from picc.verify.run import load_table
from picc.verify.spin import available


def _draw(seed: int, d: str) -> tuple[str, str, set[str], Item] | str:
    """Seed ``seed``'s spec written into ``d``: (text, instance label,
    features, item to compare), or the text of a spec that does not check."""
    g = generate(RandomChooser(seed))
    path = os.path.join(d, f"g{seed}.pi")
    with open(path, "w", encoding="utf-8") as f:
        f.write(g.text)
    table, _ = load_table(path, Diagnostics())
    if table is None:
        return g.text
    label = g.instance + (f" --faults {','.join(sorted(g.faults))}" if g.faults else "")
    return g.text, label, g.features, (path, table, parse_instance(g.instance), g.faults)


_ARGS: argparse.Namespace | None = None


def _compare(items: list[Item], workdir: str) -> list[Outcome]:
    assert _ARGS is not None
    return compare_batch(items, workdir, timeout=_ARGS.timeout,
                         options=Options(max_states=5000), memlim_mb=256, cpu_s=_ARGS.cpu)


def _one(seed: int) -> tuple[int, str, str, set[str], Outcome | None]:
    """A worker's job (``--jobs``): one seed drawn and compared in a
    directory of its own."""
    with tempfile.TemporaryDirectory() as d:
        drawn = _draw(seed, d)
        if isinstance(drawn, str):
            return seed, drawn, "", set(), None
        text, label, features, item = drawn
        return seed, text, label, features, _compare([item], os.path.join(d, "pan"))[0]


def _init(args: argparse.Namespace) -> None:
    global _ARGS
    _ARGS = args


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--specs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=1,
                    help="specs per pan (pan's state vector holds every model of its batch)")
    ap.add_argument("--jobs", type=int, default=1,
                    help="worker processes, each comparing one spec at a time (--batch 1)")
    ap.add_argument("--timeout", type=float, default=60.0, help="wall seconds per pan run")
    ap.add_argument("--cpu", type=int, default=2, help="CPU seconds per pan run")
    args = ap.parse_args()
    if not available():
        print("spin or gcc is not installed")
        return 2
    if args.jobs > 1 and args.batch != 1:
        ap.error("--jobs needs --batch 1")
    _init(args)
    t0 = time.perf_counter()
    agreed = skipped = 0
    bad: list[tuple[int, str, str, list[Mismatch]]] = []
    features: collections.Counter[str] = collections.Counter()
    props: collections.Counter[str] = collections.Counter()
    seeds = range(args.seed, args.seed + args.specs)

    def record(seed: int, text: str, inst: str, oc: Outcome) -> None:
        nonlocal agreed, skipped
        if oc.mismatches:
            bad.append((seed, text, inst, oc.mismatches))
            print(f"  DISAGREEMENT seed {seed} ({inst}): "
                  + "; ".join(f"{m.prop}: picc {m.picc}, SPIN {m.spin or 'no error'}"
                              f" {m.detail[:160]}" for m in oc.mismatches), flush=True)
        elif oc.skipped:
            skipped += 1
        else:
            agreed += 1
            for name, holds in oc.picc.items():
                props[f"{name} {'holds' if holds else 'fails'}"] += 1
        done = agreed + skipped + len(bad)
        if done % 100 == 0 or done == args.specs:
            print(f"  {done} specs: {agreed} agree, {skipped} skipped, {len(bad)} disagree "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)

    if args.jobs > 1:
        with multiprocessing.Pool(args.jobs, initializer=_init, initargs=(args,)) as pool:
            for seed, text, inst, feats, oc in pool.imap(_one, seeds, chunksize=4):
                if oc is None:
                    print(f"seed {seed}: the generator made a spec that does not check:\n{text}")
                    return 1
                features.update(feats)
                record(seed, text, inst, oc)
    else:
        with tempfile.TemporaryDirectory() as d:
            batch: list[tuple[int, str, str, Item]] = []

            def flush() -> None:
                if batch:
                    outcomes = _compare([b[3] for b in batch], os.path.join(d, "pan"))
                    for (seed, text, inst, _), oc in zip(batch, outcomes):
                        record(seed, text, inst, oc)
                batch.clear()

            for seed in seeds:
                drawn = _draw(seed, d)
                if isinstance(drawn, str):
                    print(f"seed {seed}: the generator made a spec that does not check:\n{drawn}")
                    return 1
                text, label, feats, item = drawn
                features.update(feats)
                batch.append((seed, text, label, item))
                if len(batch) >= args.batch or sum(
                        channels_needed(b[3][1], b[3][2]) for b in batch) > 200:
                    flush()
            flush()
    total = time.perf_counter() - t0
    print(f"\n{args.specs} generated specs (seeds {args.seed}..{args.seed + args.specs - 1}) "
          f"in {total:.0f} s: {agreed} agree on every property, {skipped} skipped "
          f"(state space over the caps), {len(bad)} disagree")
    print("features: " + ", ".join(f"{k} {v}" for k, v in sorted(features.items())))
    print("verdicts compared: " + ", ".join(f"{k} {v}" for k, v in sorted(props.items())))
    for seed, text, inst, mism in bad:
        print(f"\nDISAGREEMENT seed {seed}, instance {inst!r}:\n{text}")
        for m in mism:
            print(f"  {m}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
