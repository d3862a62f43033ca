"""The pretty-printer: a spec back in canonical notation.

``format_spec(spec)`` prints any :class:`~picc.syntax.ast.Spec` -- behaviors,
interfaces, automata, roles, imports -- so that parsing the text gives the
same AST (spans aside).  Canonical means:

* one item after another, separated by a blank line, in source order;
* inside a behavior, one definition per line, ``=`` aligned;
* ``(new x)(P)`` around a prefixed, parallel, choice or match body, as
  the paper writes (νx)(...);
* ``||`` for parallel composition, ``True``/``False`` for the constants,
  ``'x`` and ``x`` for a prefix with no objects, a trailing ``. 0`` only
  where the source wrote one;
* parentheses only where precedence needs them (``||`` < ``+`` < prefix
  forms; ``or`` < ``and`` < ``not``; ``+ -`` < ``*`` < unary ``-``);
* an automaton's parameters, then ``var``, then ``initial``, then modes;
  in a transition the resets, then the emitted signals;
* the signals one ``signal`` line of an interface declares on one line (a
  declaration per line stays one, with its comment).

Comments are not part of the AST; ``format_spec(spec, source)`` puts the
source's comments back (:mod:`picc.fmt_comments`): each printed line is
tagged with the source line it comes from, an own-line comment goes before
the line printed for what follows it in the source, an end-of-line comment
after the line printed for the code it ends.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from picc.syntax import ast

INDENT = "    "

# A printed line: the source line it comes from, whether it closes a block
# (``}``), and its text.  Blank lines between items have no source line.
Line = tuple[int, bool, str]

# ------------------------------------------------------------------ values


def value(v: ast.Value) -> str:
    if isinstance(v, ast.Const):
        return "True" if v.value else "False"
    return v.text


def _values(vs: tuple[ast.Value, ...]) -> str:
    return ", ".join(value(v) for v in vs)


def prefix(p: ast.Prefix) -> str:
    if isinstance(p, ast.Output):
        return f"'{p.channel.text}<{_values(p.objects)}>" if p.objects else f"'{p.channel.text}"
    if isinstance(p, ast.Input):
        return (f"{p.channel.text}({', '.join(b.text for b in p.binders)})" if p.binders
                else p.channel.text)
    if isinstance(p, ast.After):
        return f"after({p.text})"
    return "tau"


# --------------------------------------------------------------- processes

_PAR, _CHOICE, _PREFIXED = 0, 1, 2


def _level(p: ast.Process) -> int:
    if isinstance(p, ast.Par):
        return _PAR
    if isinstance(p, ast.Choice):
        return _CHOICE
    return _PREFIXED


def process(p: ast.Process, level: int = _PAR) -> str:
    """``p`` printed where a process of precedence ``level`` is expected."""
    text = _process(p)
    return f"({text})" if _level(p) < level else text


def _process(p: ast.Process) -> str:
    if isinstance(p, ast.Nil):
        return "0"
    if isinstance(p, ast.Seq):
        head = prefix(p.prefix)
        if isinstance(p.body, ast.Nil) and p.body.implicit:
            return head
        return f"{head} . {process(p.body, _PREFIXED)}"
    if isinstance(p, ast.Par):
        return " || ".join(process(q, _CHOICE) for q in p.parts)
    if isinstance(p, ast.Choice):
        return " + ".join(process(q, _PREFIXED) for q in p.branches)
    if isinstance(p, ast.Repl):
        return "!" + process(p.body, _PREFIXED)
    if isinstance(p, ast.Restrict):
        names = ", ".join(n.text for n in p.names)
        if isinstance(p.body, (ast.Seq, ast.Par, ast.Choice, ast.Match)):
            return f"(new {names})({_process(p.body)})"     # as the paper writes (νy)(...)
        return f"(new {names}) {process(p.body, _PREFIXED)}"
    if isinstance(p, ast.Match):
        arms = ", ".join(f"{'_' if a.pattern is None else value(a.pattern)} => {process(a.body)}"
                         for a in p.arms)
        return f"{p.subject.text}:[{arms}]"
    if isinstance(p, ast.Call):
        return f"{p.name.text}({_values(p.args)})" if p.has_parens else p.name.text
    raise TypeError(f"not a process: {p!r}")


def _head(d: ast.Definition) -> str:
    if d.has_parens:
        return f"{d.name.text}({', '.join(x.text for x in d.params)})"
    return d.name.text


def _behavior_lines(b: ast.Behavior) -> list[Line]:
    heads = [_head(d) for d in b.definitions]
    width = max((len(h) for h in heads), default=0)
    lines: list[Line] = [(b.span.line, False, f"behavior {b.name.text} {{")]
    lines += [(d.span.line, False, f"{INDENT}{h.ljust(width)} = {process(d.body)}")
              for h, d in zip(heads, b.definitions)]
    lines.append((b.span.end_line, True, "}"))
    return lines


def behavior(b: ast.Behavior) -> str:
    return _text(_behavior_lines(b))


# -------------------------------------------------------------- interfaces


def _types(ts: tuple[str, ...]) -> str:
    return f"({', '.join(ts)})"


def member(m: ast.Member) -> str:
    params = _types(m.params) if m.params else ""
    if m.kind == "service":
        return f"service {m.name.text}{params} -> {_types(m.results)}"
    if m.kind == "law":
        return f"law {m.name.text}{params} : {m.axis}"
    if m.kind == "observable":
        return f"observable {m.name.text}{params} : {m.unit}"
    if m.kind == "signal":
        return f"signal {m.name.text}"
    return f"{m.kind} {m.name.text}{params}"


def _interface_lines(i: ast.Interface) -> list[Line]:
    ext = f" extends {', '.join(e.text for e in i.extends)}" if i.extends else ""
    lines: list[Line] = [(i.span.line, False, f"interface {i.name.text}{ext} {{")]
    k = 0
    while k < len(i.members):
        m = i.members[k]
        if m.kind == "signal":
            names = []
            while (k < len(i.members) and i.members[k].kind == "signal"
                   and i.members[k].span.line == m.span.line):    # a line as written
                names.append(i.members[k].name.text)
                k += 1
            lines.append((m.span.line, False, f"{INDENT}signal {', '.join(names)}"))
            continue
        lines.append((m.span.line, False, INDENT + member(m)))
        k += 1
    lines.append((i.span.end_line, True, "}"))
    return lines


def interface(i: ast.Interface) -> str:
    return _text(_interface_lines(i))


# ----------------------------------------------------------------- automata

_E_ADD, _E_MUL, _E_UNARY = 0, 1, 2


def _expr_level(e: ast.Expr) -> int:
    if isinstance(e, ast.BinOp):
        return _E_MUL if e.op == "*" else _E_ADD
    return _E_UNARY


def expr(e: ast.Expr, level: int = _E_ADD) -> str:
    text = _expr(e)
    return f"({text})" if _expr_level(e) < level else text


def _expr(e: ast.Expr) -> str:
    if isinstance(e, ast.Number):
        return e.text
    if isinstance(e, ast.Name):
        return e.ident.text
    if isinstance(e, ast.ObsCall):
        return f"{e.name.text}({', '.join(a.text for a in e.args)})"
    if isinstance(e, ast.Abs):
        return f"|{expr(e.operand)}|"
    if isinstance(e, ast.Neg):
        return "-" + expr(e.operand, _E_UNARY)
    if isinstance(e, ast.BinOp):
        if e.op == "*":
            return f"{expr(e.left, _E_MUL)} * {expr(e.right, _E_UNARY)}"
        return f"{expr(e.left, _E_ADD)} {e.op} {expr(e.right, _E_MUL)}"
    raise TypeError(f"not an expression: {e!r}")


_G_OR, _G_AND, _G_NOT = 0, 1, 2


def _guard_level(g: ast.Guard) -> int:
    if isinstance(g, ast.BoolOp):
        return _G_OR if g.op == "or" else _G_AND
    return _G_NOT


def guard(g: ast.Guard, level: int = _G_OR) -> str:
    text = _guard(g)
    return f"({text})" if _guard_level(g) < level else text


def _guard(g: ast.Guard) -> str:
    if isinstance(g, ast.Compare):
        return f"{expr(g.left)} {g.op} {expr(g.right)}"
    if isinstance(g, ast.Not):
        return "not " + guard(g.operand, _G_NOT)
    if isinstance(g, ast.BoolOp):
        # an operand that is itself an `or` (or an `and` inside an `and`) came
        # from parentheses: keep them
        inner = _G_AND if g.op == "or" else _G_NOT
        return f" {g.op} ".join(guard(o, inner) for o in g.operands)
    raise TypeError(f"not a guard: {g!r}")


def _reset(r: ast.Reset) -> str:
    return f"{r.target.text} := {r.source.text}"


def _initial(i: ast.Initial) -> str:
    resets = f" / {', '.join(_reset(r) for r in i.resets)}" if i.resets else ""
    return f"initial {i.mode.text}{resets}"


def _transition(t: ast.Transition) -> str:
    if t.signal is not None:
        trigger = f"on {t.signal.text}" + (f" when {guard(t.guard)}" if t.guard else "")
    else:
        assert t.guard is not None
        trigger = f"when {guard(t.guard)}"
    actions = [_reset(r) for r in t.resets] + [e.signal.text for e in t.emits]
    acts = f" / {', '.join(actions)}" if actions else ""
    target = f"become {t.target.text}" if t.become else t.target.text
    prio = f" priority {t.priority}" if t.priority is not None else ""
    return f"{trigger}{acts} -> {target}{prio}"


def _flow(f: ast.Flow) -> str:
    args = f"({', '.join(a.text for a in f.args)})" if f.args else ""
    return f"{f.variable.text}' = {f.law.text}{args}"


def _automaton_lines(a: ast.Automaton) -> list[Line]:
    lines: list[Line] = [(a.span.line, False, f"automaton {a.name.text} {{")]
    for p in a.params:
        unit = f": {p.unit}" if p.unit else ""
        lines.append((p.span.line, False, f"{INDENT}param {p.name.text}{unit} = {p.default.text}"))
    if a.variables:
        lines.append((a.variables[0].span.line, False,
                      f"{INDENT}var {', '.join(v.text for v in a.variables)}"))
    for i in ((a.initial,) if a.initial else ()) + tuple(getattr(a, "more_initials", ())):
        lines.append((i.span.line, False, INDENT + _initial(i)))
    for m in a.modes:
        lines.append((m.span.line, False, f"{INDENT}mode {m.name.text} {{"))
        lines += [(f.span.line, False, INDENT * 2 + _flow(f)) for f in m.flows]
        lines += [(t.span.line, False, INDENT * 2 + _transition(t)) for t in m.transitions]
        lines.append((m.span.end_line, True, INDENT + "}"))
    lines.append((a.span.end_line, True, "}"))
    return lines


def automaton(a: ast.Automaton) -> str:
    return _text(_automaton_lines(a))


# -------------------------------------------------------------------- items


def _text(lines: list[Line]) -> str:
    return "\n".join(text for _, _, text in lines)


def _item_lines(i: ast.Item) -> list[Line]:
    if isinstance(i, ast.Behavior):
        return _behavior_lines(i)
    if isinstance(i, ast.Interface):
        return _interface_lines(i)
    if isinstance(i, ast.Automaton):
        return _automaton_lines(i)
    if isinstance(i, ast.Role):
        return [(i.span.line, False, f"role {i.behavior.text} : {i.automaton.text}")]
    if isinstance(i, ast.Import):
        return [(i.span.line, False, f'import "{i.path}"')]
    raise TypeError(f"not an item: {i!r}")


def item(i: ast.Item) -> str:
    return _text(_item_lines(i))


@contextmanager
def _deep() -> Iterator[None]:
    """Room for the deepest AST the parser builds (MAX_DEPTH levels)."""
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 20_000))
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


def spec_lines(spec: ast.Spec) -> list[Line]:
    """The whole spec's printed lines, blank lines between items included."""
    with _deep():
        parts = [_item_lines(i) for i in spec.items]
    if not parts:
        return []
    # a role or an import after another of its kind stays on the next line
    out = list(parts[0])
    for prev, cur, lines in zip(spec.items, spec.items[1:], parts[1:]):
        same_small = type(prev) is type(cur) and isinstance(cur, (ast.Role, ast.Import))
        if not same_small:
            out.append((0, False, ""))
        out += lines
    return out


def format_spec(spec: ast.Spec, source: str | None = None) -> str:
    """The whole spec in canonical notation, ending with a newline; with the
    ``source`` it was parsed from, the source's comments are kept."""
    lines = spec_lines(spec)
    if source is not None:
        from picc.fmt_comments import with_comments
        return with_comments(lines, source)
    return _text(lines) + "\n" if lines else ""
