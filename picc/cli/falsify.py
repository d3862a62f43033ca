"""``picc falsify CAMPAIGN.toml --requirement NAME``: search the campaign's
axes for the scenario with the lowest robustness of a requirement
(differential evolution, each generation evaluated in parallel on the Dask
cluster) and write it as a scenario that ``picc simulate`` replays."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from picc.cli.sweep import add_engine_args, check_engine_args, engine_client, load


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("falsify", help="search a campaign for the worst run of a requirement",
                       description=__doc__)
    p.add_argument("campaign", metavar="CAMPAIGN.toml",
                   help="the campaign: a scenario, its ranges and requirements (docs/campaigns.md)")
    p.add_argument("--requirement", metavar="NAME",
                   help="the requirement to falsify (default: the campaign's "
                   "falsify.requirement, or its only requirement)")
    p.add_argument("--budget", type=int, default=None, metavar="N",
                   help="simulations at most (default: falsify.budget, else 60)")
    p.add_argument("--seed", type=int, default=None, help="the optimiser's seed")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default out/<campaign name>-falsify)")
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    add_engine_args(p)
    p.set_defaults(func=run)


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def worst_toml(c: Any, overrides: dict[str, Any], target: Path, comment: str) -> str:
    """The worst run's scenario as TOML, its spec path relative to ``target``."""
    import tomli_w

    from picc.campaign.overrides import apply
    data = apply(c.base, overrides)
    sc = data.setdefault("scenario", {})
    spec = sc.get("spec")
    if isinstance(spec, str):
        absolute = os.path.normpath(os.path.join(os.path.dirname(c.scenario_path), spec))
        sc["spec"] = os.path.relpath(absolute, target.parent.resolve())
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + "\n" + tomli_w.dumps(data)


def run(args: argparse.Namespace) -> int:
    from picc.campaign.engine import Recorder
    from picc.campaign.falsify import search

    bad = check_engine_args(args, "falsify")
    if bad is None and args.budget is not None and args.budget < 5:
        bad = "picc falsify: --budget must be >= 5 (the smallest population)"
    if bad:
        print(bad, file=sys.stderr)
        return 2
    c, rc = load(args.campaign, "falsify", as_json=args.json)
    if c is None:
        return rc
    known = dict(c.requirements)
    own = c.base.get("requirements")
    if isinstance(own, dict):
        known = {**{k: v for k, v in own.items() if isinstance(v, str)}, **known}
    name = args.requirement or c.falsify.requirement or (next(iter(known)) if len(known) == 1
                                                        else None)
    if name is None:
        print(f"picc falsify: say which requirement with --requirement (the campaign has: "
              f"{', '.join(known) or 'none'})", file=sys.stderr)
        return 2
    if name not in known:
        print(f"picc falsify: no requirement `{name}` in the campaign or its scenario (it has: "
              f"{', '.join(known) or 'none'})", file=sys.stderr)
        return 2
    axes = c.falsify.axes if c.falsify.axes is not None else c.axes
    if not axes:
        print("picc falsify: the campaign has no axes to search ([axes] or [falsify.axes])",
              file=sys.stderr)
        return 1
    budget = args.budget or c.falsify.budget
    seed = c.falsify.seed if args.seed is None else args.seed
    out = Path(args.out) if args.out else Path("out") / f"{c.name}-falsify"
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs.jsonl").unlink(missing_ok=True)
    recorder = Recorder(out)
    from picc.cli.sweep import Progress
    progress = Progress(budget, 0, not (args.no_progress or args.json), f"falsify {name}")

    def record(rec: dict[str, Any]) -> None:
        recorder(rec)
        progress.tick(rec.get("status") != "ok")
    from picc.campaign.engine import Stopped, base_of
    from picc.cli.interrupt import graceful
    try:
        with graceful() as stop, engine_client(args, base_of(c)) as client:
            res = search(c, name, budget, client, population=c.falsify.population, seed=seed,
                         on_record=record, stop=stop)
    except (KeyboardInterrupt, Stopped):
        print("picc falsify: interrupted", file=sys.stderr)
        return 130
    finally:
        progress.close()
        recorder.close()
    failed = [e for e in res.evaluations if e[2]]
    with (out / "evaluations.csv").open("w", encoding="utf-8") as f:
        names = [a.name for a in axes]
        f.write(",".join([*names, f"req_{name}", "error"]) + "\n")
        for vals, rob, err in res.evaluations:
            cells = [repr(vals[n]) if isinstance(vals[n], float) else str(vals[n]) for n in names]
            cells.append("" if math.isinf(rob) else repr(rob))
            cells.append(json.dumps(err) if err else "")
            f.write(",".join(cells) + "\n")
    found = math.isfinite(res.robustness)
    worst = out / "worst.toml"
    if found:
        comment = (f"The worst run picc falsify found for requirement `{name}` "
                   f"({known[name]}) of campaign {c.name}:\n"
                   f"robustness {res.robustness!r} after {res.simulations} simulations, at\n"
                   + "\n".join(f"  {k} = {_fmt(v)}" for k, v in res.values.items())
                   + f"\nReplay it with: picc simulate {worst}")
        worst.write_text(worst_toml(c, res.overrides, worst, comment), encoding="utf-8")
    verdict = ("VIOLATED" if res.robustness < 0 else "satisfied" if res.robustness > 0
               else "on the boundary") if found else "no successful run"
    if args.json:
        print(json.dumps({"requirement": name, "formula": known[name],
                          "robustness": res.robustness if found else None,
                          "violated": found and res.robustness < 0,
                          "values": res.values, "simulations": res.simulations,
                          "population": res.population, "generations": res.generations,
                          "failed_runs": len(failed),
                          "worst": str(worst) if found else None}, indent=2))
    else:
        print(f"requirement {name} ({known[name]}): least robustness "
              f"{res.robustness:.6g} ({verdict}) after {res.simulations} simulations "
              f"(population {res.population}, {res.generations} generations)"
              if found else f"requirement {name}: {verdict} in {res.simulations} simulations")
        for k, v in res.values.items():
            print(f"  {k} = {_fmt(v)}")
        if failed:
            print(f"  {len(failed)} runs failed; the first: {failed[0][2]}")
        if found:
            print(f"  wrote {worst} (replay: picc simulate {worst}), {out}/evaluations.csv")
    return 0 if found else 1
