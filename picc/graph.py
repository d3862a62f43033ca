"""Graphviz DOT for a checked spec: each automaton and each behavior.

In memory only (``picc graph`` writes the files and runs ``dot``).  The text
is deterministic: nodes and edges in source order, no timestamps.

- An automaton reads like the paper's figures (Figure 5, the follower's automaton):
  modes are ellipses with the mode's name over its flows (``ẋ = f_x(L)``),
  the initial mode has an arrow from a point labelled with the initial
  resets, edges are labelled ``trigger [guard] / resets, emits`` and a
  ``become`` target is a rectangle named after the role it starts (the
  Joiner's last state, "Follower"); a frame encloses the automaton.
- A behavior shows its definitions (the entry point doubled), its calls
  (solid edges, labelled with the arguments), its continuations into other
  behaviors (dashed rectangles: a change of role) and the interface names
  and broadcast it uses (dotted edges: out of a definition for a π output,
  into it for a π input).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from picc.check.automata import declared_automata
from picc.check.guards import guard_text
from picc.check.model import Program
from picc.syntax import ast

DOT_MARKS = {"x": "\u1e8b", "y": "\u1e8f"}     # ẋ, ẏ
FONT = "Helvetica"


def quote(text: str) -> str:
    """A DOT string literal; ``\\n`` in ``text`` becomes a centred line break."""
    body = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{body}"'


def _reset_text(resets: tuple[ast.Reset, ...]) -> str:
    return ", ".join(f"{r.target.text} := {r.source.text}" for r in resets)


def flow_text(f: ast.Flow) -> str:
    var = DOT_MARKS.get(f.variable.text, f.variable.text + "'")
    args = f"({', '.join(a.text for a in f.args)})" if f.args else ""
    return f"{var} = {f.law.text}{args}"


def transition_label(t: ast.Transition) -> str:
    """``align_start / L' := L, L := ldr``; ``[|dist_x(L) - d_x| < eps_x] / align_done``."""
    head = []
    if t.signal is not None:
        head.append(t.signal.text)
    if t.guard is not None:
        head.append(f"[{guard_text(t.guard)}]")
    actions = [_reset_text(t.resets)] if t.resets else []
    actions += [e.signal.text for e in t.emits]
    text = " ".join(head)
    if actions:
        text += " / " + ", ".join(actions)
    if t.priority is not None:
        text += f"\npriority {t.priority}"
    return text


def _role_name(prog: Program, automaton: str) -> str:
    for r in prog.roles.values():
        if r.automaton.text == automaton:
            return r.behavior.text
    return automaton


def automaton_dot(prog: Program, a: ast.Automaton) -> str:
    """The automaton as a DOT digraph."""
    name = a.name.text
    out = [f"digraph {quote(name)} {{",
           f"    graph [fontname={quote(FONT)}, nodesep=0.6, ranksep=0.7];",
           f"    node [fontname={quote(FONT)}, shape=ellipse, margin=\"0.25,0.1\"];",
           f"    edge [fontname={quote(FONT)}, fontsize=11];",
           f"    subgraph {quote('cluster_' + name)} {{",
           f"        label={quote(name)}; labeljust=l; style=solid;"]
    ids: dict[str, str] = {}
    for i, m in enumerate(a.modes):
        ids.setdefault(m.name.text, f"m{i}")
    for m in a.modes:
        if ids[m.name.text] != f"m{a.modes.index(m)}":
            continue
        lines = [m.name.text, ""] + [flow_text(f) for f in m.flows]
        out.append(f"        {ids[m.name.text]} [label={quote(chr(10).join(lines))}];")
    becomes: dict[str, str] = {}
    for m in a.modes:
        for t in m.transitions:
            if t.become and t.target.text not in becomes:
                node = f"b{len(becomes)}"
                becomes[t.target.text] = node
                label = f"{_role_name(prog, t.target.text)}\n(becomes {t.target.text})"
                out.append(f"        {node} [shape=box, label={quote(label)}];")
    unknown: dict[str, str] = {}
    edges: list[str] = []
    for m in a.modes:
        src = ids[m.name.text]
        out_edges: list[tuple[str, str]] = []
        for t in m.transitions:
            if t.become:
                dst = becomes[t.target.text]
            elif t.target.text in ids:
                dst = ids[t.target.text]
            else:
                dst = unknown.setdefault(t.target.text, f"u{len(unknown)}")
            out_edges.append((dst, transition_label(t)))
        # a mode's self-loops are one edge with a line per transition, where the
        # first is: Graphviz draws parallel loops so close that their labels
        # run into each other
        loops = "\n".join(label for dst, label in out_edges if dst == src)
        looped = False
        for dst, label in out_edges:
            if dst == src:
                if looped:
                    continue
                looped, label = True, loops
            edges.append(f"        {src} -> {dst} [label={quote(label)}];")
    for target, node in unknown.items():
        out.append(f"        {node} [shape=ellipse, style=dashed, label={quote(target + ' ?')}];")
    out += edges
    out.append("    }")
    if a.initial is not None and a.initial.mode.text in ids:
        out.append("    init [shape=point, width=0.12, label=\"\"];")
        out.append(f"    init -> {ids[a.initial.mode.text]} "
                   f"[label={quote(_reset_text(a.initial.resets))}];")
    out.append("}")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------- behaviors

@dataclass
class _DefInfo:
    """What one definition does: local channels, free names, calls."""

    sends: list[str] = field(default_factory=list)
    receives: list[str] = field(default_factory=list)
    free_out: list[str] = field(default_factory=list)
    free_in: list[str] = field(default_factory=list)
    calls: list[ast.Call] = field(default_factory=list)
    timeouts: list[str] = field(default_factory=list)   # "after 2.0 s", in source order
    delays: list[str] = field(default_factory=list)     # after(t) as a prefix, or under !
    # the call -> the after(t) it comes after in its definition, if any
    timed_calls: dict[int, str] = field(default_factory=dict)


def _add(xs: list[str], x: str) -> None:
    if x not in xs:
        xs.append(x)


def _subprocesses(p: ast.Process) -> list[ast.Process]:
    out, stack = [], [p]
    while stack:
        q = stack.pop()
        out.append(q)
        if isinstance(q, (ast.Seq, ast.Repl, ast.Restrict)):
            stack.append(q.body)
        elif isinstance(q, ast.Par):
            stack.extend(q.parts)
        elif isinstance(q, ast.Choice):
            stack.extend(q.branches)
        elif isinstance(q, ast.Match):
            stack.extend(a.body for a in q.arms)
    return out


def _walk(d: ast.Definition) -> _DefInfo:
    info = _DefInfo()
    subs = _subprocesses(d.body)
    choices = {id(b) for p in subs if isinstance(p, ast.Choice) for b in p.branches}
    repeats = {id(p.body) for p in subs if isinstance(p, ast.Repl)}
    stack: list[tuple[ast.Process, frozenset[str], str]] = [
        (d.body, frozenset(p.text for p in d.params), "")]
    while stack:
        p, bound, timer = stack.pop()
        if isinstance(p, ast.Seq):
            pre, inner = p.prefix, bound
            if isinstance(pre, ast.After):
                timer = f"after {pre.text} s"
                if id(p) in choices:
                    _add(info.timeouts, timer)
                elif id(p) in repeats:
                    _add(info.delays, f"repeats every {pre.text} s")
                else:
                    _add(info.delays, f"waits {pre.text} s")
            elif isinstance(pre, ast.Output):
                c = pre.channel.text
                _add(info.sends if c in bound else info.free_out, c)
            elif isinstance(pre, ast.Input):
                c = pre.channel.text
                _add(info.receives if c in bound else info.free_in, c)
                inner = bound | {b.text for b in pre.binders}
            stack.append((p.body, inner, timer))
        elif isinstance(p, (ast.Par, ast.Choice)):
            parts = p.parts if isinstance(p, ast.Par) else p.branches
            stack.extend((q, bound, timer) for q in reversed(parts))
        elif isinstance(p, ast.Repl):
            stack.append((p.body, bound, timer))
        elif isinstance(p, ast.Restrict):
            stack.append((p.body, bound | {n.text for n in p.names}, timer))
        elif isinstance(p, ast.Match):
            stack.extend((a.body, bound, timer) for a in reversed(p.arms))
        elif isinstance(p, ast.Call):
            info.calls.append(p)
            if timer:
                info.timed_calls[id(p)] = timer
    return info


def _value_text(v: ast.Value) -> str:
    return v.text if isinstance(v, ast.Ident) else ("True" if v.value else "False")


def behavior_dot(prog: Program, b: ast.Behavior) -> str:
    """The behavior's definitions, calls, role changes and interface names as DOT."""
    name = b.name.text
    out = [f"digraph {quote(name)} {{",
           f"    graph [fontname={quote(FONT)}, rankdir=LR, nodesep=0.4, ranksep=0.6];",
           f"    node [fontname={quote(FONT)}, shape=box, style=rounded];",
           f"    edge [fontname={quote(FONT)}, fontsize=10];",
           f"    subgraph {quote('cluster_' + name)} {{",
           f"        label={quote('behavior ' + name)}; labeljust=l;"]
    ids: dict[str, str] = {}
    for i, d in enumerate(b.definitions):
        ids.setdefault(d.name.text, f"d{i}")
    infos: list[tuple[ast.Definition, _DefInfo]] = []
    for i, d in enumerate(b.definitions):
        if ids[d.name.text] != f"d{i}":
            continue
        info = _walk(d)
        infos.append((d, info))
        head = d.name.text + (f"({', '.join(p.text for p in d.params)})" if d.params else "")
        lines = [head]
        if info.sends:
            lines.append("sends on " + ", ".join(info.sends))
        if info.receives:
            lines.append("receives on " + ", ".join(info.receives))
        if info.timeouts:
            lines.append("times out " + ", ".join(info.timeouts))
        if info.delays:
            lines.append(", ".join(info.delays))
        extra = ", peripheries=2" if d.name.text == name else ""
        out.append(f"        {ids[d.name.text]} [label={quote(chr(10).join(lines))}{extra}];")
    out.append("    }")
    others: dict[str, str] = {}
    names: dict[str, str] = {}
    edges: list[str] = []
    for d, info in infos:
        src = ids[d.name.text]
        for c in info.calls:
            label = ", ".join(_value_text(v) for v in c.args)
            if id(c) in info.timed_calls:
                label = f"{info.timed_calls[id(c)]}: {label}" if label else info.timed_calls[id(c)]
            target = prog.resolve(name, c.name.text)
            if target is not None and target[0] == name:
                dst = ids[c.name.text]
                style = ""
            else:
                dst = others.setdefault(c.name.text, f"o{len(others)}")
                style = ", style=dashed"
            edges.append(f"    {src} -> {dst} [label={quote(label)}{style}];")
        for ch, out_dir in [(x, True) for x in info.free_out] + [(x, False) for x in info.free_in]:
            node = names.setdefault(ch, f"n{len(names)}")
            edge = f"{src} -> {node}" if out_dir else f"{node} -> {src}"
            edges.append(f"    {edge} [style=dotted, arrowsize=0.7];")
    for other, node in others.items():
        aut = prog.automaton_of(other)
        kind = ("another behavior: role change" + (f" to {aut.name.text}" if aut else "")
                if other in prog.behaviors else "unknown")
        out.append(f"    {node} [shape=box, style=dashed, label={quote(other + chr(10) + '(' + kind + ')')}];")
    for ch, node in names.items():
        member = prog.members.get(ch)
        kind = "broadcast" if ch in ("b", "r") else member.kind if member else "undeclared"
        out.append(f"    {node} [shape=plaintext, style=\"\", label={quote(ch + chr(10) + kind)}];")
    out += edges
    out.append("}")
    return "\n".join(out) + "\n"


def graphs(prog: Program) -> dict[str, str]:
    """File name -> DOT text, for every automaton and behavior of the spec and
    the files it imports."""
    files: dict[str, str] = {}
    for a in declared_automata(prog):
        files.setdefault(f"{a.name.text}.automaton.dot", automaton_dot(prog, a))
    for b in prog.behaviors.values():
        files.setdefault(f"{b.name.text}.behavior.dot", behavior_dot(prog, b))
    return dict(sorted(files.items()))
