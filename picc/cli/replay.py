"""``picc replay SPEC.pi FILE``: run the spec's generated controllers through
a counterexample that ``picc verify --counterexample FILE`` wrote and show
what they do.  A counterexample of ``--schedule periodic`` is replayed period
by period (each period one vehicle's ``step``, with the counterexample's
service answers, guards and bus order); one of the interleaving schedule as
far as the runtime's periods can follow it.  Exit 0: the controllers make
the same events as every counterexample (and the same automaton modes);
1: one diverges (its first divergence is printed) or the spec has errors;
2: usage, or FILE is unreadable, malformed or a counterexample of another
spec.  ``--scenario OUT.toml`` writes a scenario for ``picc simulate`` with
the counterexample's vehicles and join choices, where physics allows."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from picc.cli.jsonout import add_json


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("replay", help="run the generated controllers through a counterexample",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", metavar="SPEC.pi", help="the spec the counterexample is of")
    p.add_argument("file", metavar="FILE", help="the JSON file of picc verify --counterexample")
    p.add_argument("--property", action="append", metavar="NAME",
                   help="replay only this property's counterexample (repeatable)")
    p.add_argument("--events", action="store_true",
                   help="list the controllers' events, period by period")
    p.add_argument("--scenario", metavar="OUT.toml",
                   help="also write a scenario for picc simulate with the counterexample's "
                        "vehicles and join choices (where physics allows)")
    add_json(p, "print the replay's verdicts as one JSON document on standard output")
    p.set_defaults(func=run)


def _error(message: str) -> int:
    print(f"picc replay: error[V0014]: {message}", file=sys.stderr)
    return 2


MAX_FILE_BYTES = 64 * 1024 * 1024


def read_file(path: str) -> dict[str, Any] | str:
    """The counterexample file's document, or why it cannot be read."""
    from picc.paths import path_problem
    problem = path_problem(path, "a counterexample file")
    if problem is not None:
        return f"{path}: {problem[1]}"
    try:
        if os.path.getsize(path) > MAX_FILE_BYTES:
            return f"{path}: larger than {MAX_FILE_BYTES // (1024 * 1024)} MB: not a counterexample"
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as e:
        return f"{path}: cannot read it: {e.strerror or e}"
    except UnicodeDecodeError:
        return f"{path}: not UTF-8 text: not a counterexample file"
    except json.JSONDecodeError as e:
        return f"{path}:{e.lineno}:{e.colno}: not JSON: {e.msg}"
    if not isinstance(data, dict) or not isinstance(data.get("counterexamples"), list):
        return (f"{path}: not a counterexample file (picc verify --counterexample writes one: "
                "an object with a `counterexamples` list)")
    for key, kind in (("vehicles", list), ("schedule", str), ("spec_sha256", str)):
        if not isinstance(data.get(key), kind):
            return (f"{path}: `{key}` is missing or not a {kind.__name__} (written by an older "
                    "picc? verify again with --counterexample)")
    if data["schedule"] not in ("interleaving", "periodic"):
        return f"{path}: unknown schedule `{data['schedule']}`"
    for k, c in enumerate(data["counterexamples"], 1):
        if not isinstance(c, dict) or not isinstance(c.get("name"), str) \
                or not isinstance(c.get("steps"), list):
            return f"{path}: counterexample {k} has no `name` and `steps`"
    return data


def instance_of(vehicles: list[Any]) -> Any:
    """The instance of the file's ``vehicles``, or why it is not one."""
    from picc.verify.instance import Instance, VehicleSpec
    out = []
    n = len(vehicles)

    def addr(x: Any) -> bool:
        return x is None or (isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= n)
    for k, v in enumerate(vehicles, 1):
        if not (isinstance(v, dict) and v.get("addr") == k and isinstance(v.get("role"), str)
                and addr(v.get("leader")) and addr(v.get("join"))):
            return (f"vehicle {k} of `vehicles` is not {{\"addr\": {k}, \"role\": ..., "
                    "\"leader\": null or a vehicle, \"join\": null or a vehicle}")
        out.append(VehicleSpec(k, v["role"], v.get("leader"), v.get("join")))
    if not out:
        return "`vehicles` is empty"
    return Instance(tuple(out))


def run(args: argparse.Namespace) -> int:
    from picc.diagnostics import Diagnostics, SourceMap, render_all
    from picc.driver import read_text
    from picc.verify.cexfile import CounterexampleError, check_steps, decode, spec_digest

    data = read_file(args.file)
    if isinstance(data, str):
        return _error(data)
    instance = instance_of(data["vehicles"])
    if isinstance(instance, str):
        return _error(f"{args.file}: {instance}")
    diags = Diagnostics()
    text = read_text(args.spec, diags)
    if text is None:
        print(render_all(diags.sorted(), SourceMap()), file=sys.stderr)
        return 2
    if spec_digest(text) != data["spec_sha256"]:
        return _error(f"{args.file} is a counterexample of another spec (its spec_sha256 is not "
                      f"{args.spec}'s; it was written for {data.get('spec', '?')}): "
                      "verify this spec again with --counterexample")
    from picc.sim.compiled import load
    sources = SourceMap()
    ctl = load(args.spec, diags, sources)
    if ctl is None:
        print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 1
    table = ctl.program
    roles = {v.role for v in instance.vehicles} - set(table.behaviors)
    if roles:
        return _error(f"{args.file}: its instance has roles {', '.join(sorted(roles))} that "
                      f"{args.spec} has no behavior for")
    chosen = [c for c in data["counterexamples"]
              if not args.property or c["name"] in args.property]
    if args.property:
        missing = set(args.property) - {c["name"] for c in chosen}
        if missing:
            known = ", ".join(c["name"] for c in data["counterexamples"]) or "none"
            return _error(f"{args.file} has no counterexample of {', '.join(sorted(missing))} "
                          f"(it has: {known})")
    periodic = data["schedule"] == "periodic"
    results = []
    try:
        for c in chosen:
            labels = [decode(table, s, f"{args.file}: {c['name']}") for s in c["steps"]]
            check_steps(table, labels, len(instance.vehicles), f"{args.file}: {c['name']}")
            results.append((c, labels, _replay(table, instance, labels, periodic)))
    except CounterexampleError as e:
        return _error(str(e))
    except ValueError as e:
        return _error(f"{args.file}: {e}")
    except (TypeError, KeyError, IndexError, AttributeError) as e:
        # a step of the right kind whose fields are not what picc verify writes
        return _error(f"{args.file}: a step's fields are not those picc verify writes "
                      f"({type(e).__name__}: {e}); verify again with --counterexample")
    if args.scenario:
        code = _write_scenario(args, instance, results, data)
        if code:
            return code
    if args.json:
        print(json.dumps({"file": args.file, "spec": args.spec, "schedule": data["schedule"],
                          "same": all(r["same"] for _, _, r in results),
                          "counterexamples": [{"name": c["name"]} | r for c, _, r in results]},
                         indent=2))
    else:
        for c, _, r in results:
            print(_render(c["name"], r, args.events))
    return 0 if all(r["same"] for _, _, r in results) else 1


def _replay(table: Any, instance: Any, labels: list[Any], periodic: bool) -> dict[str, Any]:
    from picc.verify.replay import replay, replay_periodic, show_event
    if periodic:
        rp = replay_periodic(table, instance, labels)
        return {"same": rp.same, "periods": rp.periods, "events": len(rp.events),
                "expected_events": rp.expected, "divergence": rp.divergence or None,
                "trace": [{"period": n, "vehicle": a, "event": show_event(ev)}
                          for n, a, ev in rp.events]}
    if any(isinstance(lab, tuple) and lab and lab[0] == "period" for lab in labels):
        raise ValueError("its schedule is `interleaving` but its steps are periods")
    ri = replay(table, instance, labels)
    why = None
    if ri.diverged is not None:
        why = f"the controllers' event `{ri.diverged}` is not the counterexample's next one"
    elif not ri.same:
        why = (f"{ri.expected - ri.matched} of the counterexample's {ri.expected} events did "
               "not happen in the controllers' periods")
    return {"same": ri.same, "periods": None, "events": len(ri.events),
            "expected_events": ri.expected, "divergence": why,
            "trace": [{"period": None, "vehicle": e.vehicle, "event": str(e)}
                      for e in ri.events]}


def _render(name: str, r: dict[str, Any], events: bool) -> str:
    head = (f"{name}: " + (f"{r['periods']} periods, " if r["periods"] is not None else "")
            + f"{r['events']} events of the controllers; ")
    head += "the same events as the counterexample" if r["same"] else \
        f"DIVERGES: {r['divergence']}"
    lines = [head]
    if events:
        for t in r["trace"]:
            where = f"period {t['period']:4d} " if t["period"] is not None else ""
            lines.append(f"  {where}V{t['vehicle']:<3d} {t['event']}")
    return "\n".join(lines)


def _write_scenario(args: argparse.Namespace, instance: Any, results: list[Any],
                    data: dict[str, Any]) -> int:
    from picc.verify.toscenario import ScenarioError, scenario_text
    labels = results[0][1] if results else []
    try:
        text = scenario_text(instance, labels, args.spec, args.scenario)
    except ScenarioError as e:
        return _error(f"no scenario: {e}")
    try:
        with open(args.scenario, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as e:
        print(f"picc replay: error[V0006]: cannot write {args.scenario}: {e.strerror or e}",
              file=sys.stderr)
        return 2
    print(f"wrote {args.scenario}: run it with picc simulate {args.scenario}", file=sys.stderr)
    return 0
