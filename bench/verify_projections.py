"""Where a state space comes from: explore an instance (as ``picc verify``
does, with every reduction), then count the distinct projections of the
stored states -- what is left when names and values are erased, when the
threads at given places are left out too, when only roles and modes are
kept -- and how many threads sit at each place (docs/robust.md, "Where the
two-joiner state space comes from").

    .venv/bin/python bench/verify_projections.py SPEC --instance STR
        [--faults loss,crash] [--assume-never SIGNAL] [--max-states N]
        [--drop PLACE[,PLACE]] [--no-dead-choices]

``--drop`` names the thread places (``Tell``, ``Hear``: a definition's entry
or a state such as ``Tell.2``) left out of the third projection; a place
``Name`` drops every state of definition ``Name``.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from picc.diagnostics import Diagnostics
from picc.verify.explore import Explorer, Options
from picc.verify.instance import assume_never, parse_instance
from picc.verify.model import Model
from picc.verify.run import load_table, properties_for
from picc.verify.state import MODE, ROLE, THREADS
from picc.verify.step import Semantics


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("--instance", required=True)
    ap.add_argument("--faults", default="")
    ap.add_argument("--assume-never", default="")
    ap.add_argument("--max-states", type=int, default=2_000_000)
    ap.add_argument("--drop", default="Offer,Tell,Hear")
    ap.add_argument("--no-dead-choices", action="store_true")
    args = ap.parse_args(argv)
    diags = Diagnostics()
    table, _ = load_table(args.spec, diags)
    if table is None:
        print("\n".join(d.message for d in diags), file=sys.stderr)
        return 1
    inst = parse_instance(args.instance)
    if args.assume_never:
        inst = assume_never(inst, table, args.assume_never)
    model = Model(table)
    faults = frozenset(f for f in args.faults.split(",") if f)
    props = properties_for(model, inst, args.spec, None, None, faults)
    opts = Options(max_states=args.max_states, faults=faults,
                   dead_choices=not args.no_dead_choices)
    sem = Semantics(model, inst, freeze_inert=True, faults=faults)
    t0 = time.process_time()
    res = Explorer(model, sem, props, opts).run()
    cpu = time.process_time() - t0
    store = list(res.store)
    print(f"{args.spec} {inst.describe()} faults={sorted(faults)} "
          f"assumed={sorted(inst.never)}: {res.states} states, {res.transitions} "
          f"transitions, {cpu:.1f} s CPU, {'complete' if res.complete else 'INCOMPLETE'}")

    def place(t: tuple) -> str:
        return model.behaviors[t[0]].states[t[1]].name

    drop = {p.strip() for p in args.drop.split(",") if p.strip()}

    def dropped(name: str) -> bool:
        return name in drop or name.split(".")[0] in drop

    def skeleton(v: tuple, keep_all: bool) -> tuple:
        return (v[ROLE], v[MODE], tuple(sorted(
            place(t) for t in v[THREADS] if keep_all or not dropped(place(t)))))

    rows = [
        ("everything (the state space)", len(store)),
        ("roles, modes, threads' places (names, values, registers, requests erased)",
         len({tuple(skeleton(v, True) for v in s) for s in store})),
        (f"the same without the threads at {', '.join(sorted(drop))}",
         len({tuple(skeleton(v, False) for v in s) for s in store})),
        ("roles and modes alone", len({tuple((v[ROLE], v[MODE]) for v in s) for s in store})),
    ]
    width = max(len(r) for r, _ in rows)
    for text, n in rows:
        print(f"  {text:<{width}}  {n:>10,}")
    for a in range(len(store[0]) if store else 0):
        print(f"  vehicle position {a + 1}: {len({s[a] for s in store}):,} distinct vehicles")
    per = collections.Counter()
    for s in store:
        for v in s:
            per[sum(1 for t in v[THREADS] if dropped(place(t)))] += 1
    print("  vehicles by threads at the dropped places: "
          + ", ".join(f"{k}: {n:,}" for k, n in sorted(per.items())))
    hist = collections.Counter(place(t) for s in store for v in s for t in v[THREADS])
    print("  most frequent thread places (threads per state): " + ", ".join(
        f"{k} {n / max(1, len(store)):.2f}" for k, n in hist.most_common(8)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
