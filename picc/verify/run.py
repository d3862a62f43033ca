"""``picc verify`` as a function: spec + instance -> verdicts, statistics and
counterexamples (the command line prints what this returns)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Any

from picc.diagnostics import Diagnostics, SourceMap, Span
from picc.driver import check_file, read_text
from picc.runtime.ir import ProgramTable
from picc.verify.counterexample import Step, concretise, render_msc, render_text, steps_of
from picc.verify.explore import Options, Result, verify
from picc.verify.instance import Instance
from picc.verify.model import Model
from picc.verify.periodic import flatten
from picc.verify.properties import (
    Property,
    PropertyError,
    blocked_threads,
    builtin_properties,
    lost_threads,
    orphans_in,
    parse_properties,
)
from picc.verify.step import Semantics


@dataclass
class Verdict:
    name: str
    text: str
    holds: bool | None                  # None: unknown (state limit reached)
    reason: str = ""
    steps: list[Step] = field(default_factory=list)
    labels: list[Any] = field(default_factory=list)


@dataclass
class Report:
    spec: str
    instance: Instance
    result: Result
    verdicts: list[Verdict]
    options: Options
    # the explorer that made it, with its caches (a command leaves them to the
    # process's end: picc.cli.main.leave_to_exit)
    explorer: Any = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return all(v.holds is True for v in self.verdicts)

    @property
    def failed(self) -> bool:
        return any(v.holds is False for v in self.verdicts)

    def to_json(self) -> dict[str, Any]:
        r = self.result
        return {
            "spec": self.spec, "instance": self.instance.describe(),
            "states": r.states, "transitions": r.transitions, "seconds": round(r.seconds, 4),
            "max_rss_mb": round(r.max_rss_mb, 1), "complete": r.complete, "stopped": r.stopped,
            "limit": r.limit or None, "faults": sorted(self.options.faults),
            "assume_never": sorted(self.instance.never),
            "rejected_values": r.rejected,
            "reductions": {"symmetry": self.options.symmetry, "por": self.options.por},
            "schedule": self.options.schedule,
            "properties": [
                {"name": v.name, "text": v.text,
                 "verdict": "holds" if v.holds else ("fails" if v.holds is False else "unknown"),
                 "reason": v.reason,
                 "counterexample": [
                     {"step": s.number, "vehicle": s.vehicle, "behavior": s.behavior,
                      "definition": s.definition, "state": s.state,
                      "path": s.path or self.spec, "line": s.line,
                      "text": s.text} for s in v.steps]}
                for v in self.verdicts],
        }


def load_table(path: str, diags: Diagnostics) -> tuple[ProgramTable | None, SourceMap]:
    from picc.lower import lower
    checked = check_file(path)
    if not checked.ok or checked.program is None:
        diags.extend(checked.diags)
        return None, checked.sources
    text = read_text(path, Diagnostics())
    table = lower(checked.program, checked.diags, spec_text=text)
    diags.extend(checked.diags)
    if table is None or checked.diags.has_errors:
        return None, checked.sources
    return table, checked.sources


MAX_PROPS_BYTES = 1024 * 1024      # a properties file is a few lines; /dev/zero is refused


def properties_for(model: Model, instance: Instance, spec_path: str, props_path: str | None,
                   only: list[str] | None, faults: frozenset[str] = frozenset()) -> list[Property]:
    roles = tuple(v.role for v in instance.vehicles)
    props = builtin_properties(model, roles, faults)
    side = props_path
    if side is None:
        guess = os.path.splitext(spec_path)[0] + ".props"
        side = guess if os.path.exists(guess) else None
    if side is not None:
        from picc.diagnostics import Diagnostics
        from picc.driver import read_text
        diags = Diagnostics()
        text = read_text(side, diags, limit=MAX_PROPS_BYTES, what="a properties file")
        if text is None:
            d = diags.items[0]
            raise PropertyError(f"{d.span}: cannot read the properties: {d.message}")
        props += parse_properties(text, side, roles)
    if only:
        names = {p.name for p in props}
        for n in only:
            if n not in names:
                raise PropertyError(f"no property `{n}`; known: {', '.join(sorted(names))}")
        props = [p for p in props if p.name in only]
    return props


def check_roles(table: ProgramTable, instance: Instance) -> str | None:
    for v in instance.vehicles:
        if v.role not in table.behaviors:
            return (f"vehicle {v.addr}: no behavior `{v.role}` in the spec "
                    f"(behaviors: {', '.join(sorted(table.behaviors))})")
    return None


def run_verify(table: ProgramTable, instance: Instance, props: list[Property],
               opts: Options, spec_path: str = "") -> Report:
    model = Model(table)
    sem: Semantics
    if opts.schedule == "periodic":
        from picc.verify.periodic import PeriodicSemantics
        # a period is a vehicle's whole control period: the reductions, made
        # for single steps, are off
        sem = PeriodicSemantics(model, instance, services=opts.services)
        opts = replace(opts, por=False)
    else:
        sem = Semantics(model, instance, services=opts.services, freeze_inert=opts.por,
                        faults=opts.faults)
    result, explorer = verify(model, sem, props, opts)
    result.rejected = sem.rejected
    verdicts = []
    for p in props:
        v = result.verdicts.get(p.name)
        if v is None:
            holds: bool | None = None if p.name in result.unknown else True
            verdicts.append(Verdict(p.name, p.text, holds))
            continue
        path = v.path if v.path is not None else [result.store[i] for i in result.path(v.state)]
        concrete, last = concretise(sem, explorer.canon, path, ordered=explorer.ordered)
        # a periodic counterexample starts with the vehicles' first periods
        labels = (list(sem.startup_labels) if opts.schedule == "periodic" else []) + [
            lab for lab, _ in concrete]
        reason = v.reason
        if v.step is not None:
            # the offending step, taken from the concrete last state
            step = next((lab for lab, _ in sem.successors(last)
                         if lab[0] == v.step[0] and (
                             lab[4:5] == v.step[4:5] if lab[0] != "period" else
                             lab[2:4] == v.step[2:4] and lab[5] == v.step[5])
                         and sem.dropped_signal(lab) is not None), v.step)
            labels.append(step)
        elif p.kind == "stuck":
            lost = lost_threads(last)
            reason = ("waiting for ever: " + ", ".join(
                f"vehicle {a} at {model.behaviors[t[0]].states[t[1]].name} (its offer was lost)"
                for a, t in lost)) if lost else "nothing can move; waiting for ever: " + ", ".join(
                f"vehicle {a} at {model.behaviors[t[0]].states[t[1]].name}"
                for a, t in blocked_threads(model, last))
        elif p.kind == "deadlock":
            reason = "no step is possible; blocked: " + ", ".join(
                f"vehicle {a} at {model.behaviors[t[0]].states[t[1]].name}"
                for a, t in blocked_threads(model, last))
        elif p.kind == "orphan" and reason.startswith("never received"):
            reason = "never received: " + "; ".join(orphans_in(model, last))
        verdicts.append(Verdict(p.name, p.text, False, reason,
                                steps_of(model, flatten(labels)), labels))
    return Report(spec_path, instance, result, verdicts, opts, explorer)


def render_report(report: Report, *, msc: bool = True) -> str:
    r = report.result
    out = [f"{report.spec}: instance {report.instance.describe()}",
           f"  {r.states} states, {r.transitions} transitions, {r.seconds:.2f} s, "
           f"{r.max_rss_mb:.0f} MB peak RSS"
           + ("" if r.complete else " (stopped at the first counterexample of every property)"
              if r.stopped else " (memory bound reached: exploration incomplete)"
              if r.limit == "memory" else " (state limit reached: exploration incomplete)")
           + ("  [periodic schedule, " if report.options.schedule == "periodic" else "  [")
           + f"symmetry {'on' if report.options.symmetry else 'off'}, "
             f"partial-order reduction {'on' if report.options.por else 'off'}]"]
    out += [f"  assumed: {a} (--assume-never)" for a in report.instance.assumptions()]
    for v in report.verdicts:
        word = {True: "holds", False: "FAILS", None: "unknown"}[v.holds]
        out.append(f"  {v.name}: {word}  ({v.text})")
    for v in report.verdicts:
        if v.holds is False:
            out.append("")
            out.append(f"counterexample to {v.name} ({len(v.steps)} steps): {v.reason}".rstrip(": "))
            out.append(render_text(v.steps, report.spec))
            if msc:
                out.append("")
                out.append("vehicles: " + ", ".join(f"V{x.addr} {x.role}"
                                                   for x in report.instance.vehicles))
                out.append(render_msc(v.steps, [x.addr for x in report.instance.vehicles]))
    return "\n".join(out)


def instance_error_span(path: str) -> Span:
    return Span(path, 1, 1, 1, 1)
