"""Text to AST.  The only module that touches lark.

``parse(text, path, diags)`` returns a :class:`~picc.syntax.ast.Spec` and adds
every syntax error it finds to ``diags``.  After an error the parser resumes
at the next definition or declaration (the part in error is skipped), so one
run reports every broken definition rather than only the first.
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources
from typing import Any, Iterable

from lark import Lark, Token, v_args
from lark.visitors import Transformer_NonRecursive
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from picc.diagnostics import Diagnostics, Span
from picc.syntax import ast

RESERVED = frozenset({"True", "False", "T", "F", "new", "tau", "behavior"})
MAX_IDENT = 255          # characters in one identifier
MAX_DEPTH = 1000         # nesting of processes or expressions
MAX_SYNTAX_ERRORS = 50   # after this many, stop resynchronising

# How the user should read each terminal in "expected ..." messages.
_TERMINAL_WORDS = {
    "NAME": "a name",
    "PNAME": "a process name",
    "PRIMED": "a primed leader variable (L')",
    "DERIV": "a flow variable (x' or y')",
    "TRUE": "True",
    "FALSE": "False",
    "NEW": "`new`",
    "TAU": "`tau`",
    "ZERO": "`0`",
    "PAR_OP": "`||`",
    "SIGNED_NUMBER": "a number",
    "INT": "a whole number",
    "STRING": "a quoted path",
    "TYPE": "a type (vehicle, bool or name)",
    "AXIS": "an axis (longitudinal or lateral)",
    "UNIT": "a unit (m, s, m/s, ...)",
    "COMPARE": "a comparison (<, <=, >, >=, ==)",
    "$END": "the end of the file",
}


class SyntaxProblem(Exception):
    """Raised inside the transformer for a well-formed parse that breaks a lexical rule."""

    def __init__(self, code: str, message: str, span: Span) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.span = span


@lru_cache(maxsize=1)
def _grammar() -> str:
    return resources.files("picc.syntax").joinpath("picc.lark").read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _lark() -> Lark:
    return Lark(_grammar(), parser="lalr", lexer="contextual", propagate_positions=True,
                maybe_placeholders=True)


@lru_cache(maxsize=1)
def bare_lark() -> Lark:
    """The grammar with no transformer: lark's own parse tree (for benchmarks)."""
    return Lark(_grammar(), parser="lalr", lexer="contextual")


def _describe(term: str) -> str:
    if term in _TERMINAL_WORDS:
        return _TERMINAL_WORDS[term]
    try:
        pattern = bare_lark().get_terminal(term).pattern
    except KeyError:
        return term
    if pattern.type == "str":
        return f"`{pattern.value}`"
    return term.lower()


def describe_expected(expected: Iterable[str]) -> str:
    words = sorted({_describe(t) for t in expected})
    if not words:
        return "nothing more"
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]


# --------------------------------------------------------------- transformer

def _span(path: str, meta: Any) -> Span:
    return Span(path, meta.line, meta.column, meta.end_line, meta.end_column)


def _tspan(path: str, tok: Token) -> Span:
    return Span(path, tok.line or 1, tok.column or 1, tok.end_line or tok.line or 1,
                tok.end_column or (tok.column or 1) + len(tok))


class _ToAst(Transformer_NonRecursive):
    """Builds AST nodes bottom-up during LALR parsing (no recursion)."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self.path = path
        self.depth: dict[int, int] = {}

    # -- helpers
    def _ident(self, tok: Token, *, process: bool | None = None) -> ast.Ident:
        span = _tspan(self.path, tok)
        text = str(tok)
        if len(text) > MAX_IDENT:
            raise SyntaxProblem("E0006", f"identifier is {len(text)} characters long; "
                                f"picc accepts at most {MAX_IDENT}", span)
        if text in RESERVED:
            raise SyntaxProblem("E0007", f"`{text}` is reserved and cannot be used as a "
                                f"{'process name' if text[0].isupper() else 'name'}", span)
        return ast.Ident(text, span)

    def _nest(self, node: Any, *children: Any) -> Any:
        d = 1 + max((self.depth.get(id(c), 0) for c in children), default=0)
        if d > MAX_DEPTH:
            raise SyntaxProblem("E0005", f"nested more than {MAX_DEPTH} levels deep",
                                node.span)
        self.depth[id(node)] = d
        return node

    # -- values
    def name_value(self, c: list[Token]) -> ast.Ident:
        return self._ident(c[0])

    def true_value(self, c: list[Token]) -> ast.Const:
        return ast.Const(True, _tspan(self.path, c[0]))

    def false_value(self, c: list[Token]) -> ast.Const:
        return ast.Const(False, _tspan(self.path, c[0]))

    # -- prefixes
    @v_args(meta=True)
    def output(self, meta: Any, c: list[Any]) -> ast.Output:
        objs = tuple(v for v in (c[1] or ()) if v is not None)
        return ast.Output(self._ident(c[0]), objs, _span(self.path, meta))

    def out_objects(self, c: list[Any]) -> tuple[Any, ...]:
        return tuple(v for v in c if v is not None)

    @v_args(meta=True)
    def input(self, meta: Any, c: list[Any]) -> ast.Input:
        binders = tuple(c[1] or ())
        return ast.Input(self._ident(c[0]), binders, _span(self.path, meta))

    def in_binders(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(t) for t in c if t is not None)

    def tau(self, c: list[Token]) -> ast.Tau:
        return ast.Tau(_tspan(self.path, c[0]))

    # -- processes
    @v_args(meta=True)
    def seq(self, meta: Any, c: list[Any]) -> ast.Seq:
        return self._nest(ast.Seq(c[0], c[1], _span(self.path, meta)), c[1])

    @v_args(meta=True)
    def last(self, meta: Any, c: list[Any]) -> ast.Seq:
        p = c[0]
        end = Span(self.path, p.span.end_line, p.span.end_column, p.span.end_line, p.span.end_column)
        return ast.Seq(p, ast.Nil(end, implicit=True), _span(self.path, meta))

    @v_args(meta=True)
    def repl(self, meta: Any, c: list[Any]) -> ast.Repl:
        return self._nest(ast.Repl(c[0], _span(self.path, meta)), c[0])

    @v_args(meta=True)
    def restrict(self, meta: Any, c: list[Any]) -> ast.Restrict:
        names = tuple(self._ident(t) for t in c[1:-1])
        return self._nest(ast.Restrict(names, c[-1], _span(self.path, meta)), c[-1])

    @v_args(meta=True)
    def match(self, meta: Any, c: list[Any]) -> ast.Match:
        arms = tuple(a for a in c[1:] if isinstance(a, ast.Arm))
        return self._nest(ast.Match(self._ident(c[0]), arms, _span(self.path, meta)), *arms)

    @v_args(meta=True)
    def arm(self, meta: Any, c: list[Any]) -> ast.Arm:
        pattern = c[0]
        if isinstance(pattern, ast.Ident) and pattern.text == "_":
            pattern = None
        return self._nest(ast.Arm(pattern, c[1], _span(self.path, meta)), c[1])

    @v_args(meta=True)
    def nil(self, meta: Any, c: list[Any]) -> ast.Nil:
        return ast.Nil(_span(self.path, meta))

    @v_args(meta=True)
    def call(self, meta: Any, c: list[Any]) -> ast.Call:
        args = c[1]
        return ast.Call(self._ident(c[0]), tuple(args) if args is not None else (),
                        _span(self.path, meta), has_parens=args is not None)

    def call_args(self, c: list[Any]) -> tuple[Any, ...]:
        return tuple(v for v in c if v is not None)

    @v_args(meta=True)
    def par(self, meta: Any, c: list[Any]) -> ast.Par:
        parts = tuple(p for p in c if not isinstance(p, Token))
        return self._nest(ast.Par(parts, _span(self.path, meta)), *parts)

    @v_args(meta=True)
    def choice(self, meta: Any, c: list[Any]) -> ast.Choice:
        return self._nest(ast.Choice(tuple(c), _span(self.path, meta)), *c)

    # -- behaviors
    @v_args(meta=True)
    def definition(self, meta: Any, c: list[Any]) -> ast.Definition:
        params = c[1]
        return ast.Definition(self._ident(c[0]), tuple(params) if params is not None else (),
                              c[2], _span(self.path, meta), has_parens=params is not None)

    def def_params(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(t) for t in c if t is not None)

    @v_args(meta=True)
    def behavior(self, meta: Any, c: list[Any]) -> ast.Behavior:
        return ast.Behavior(self._ident(c[0]), tuple(c[1:]), _span(self.path, meta))

    # -- interfaces
    def type_list(self, c: list[Any]) -> tuple[str, ...]:
        return tuple(str(t) for t in c if t is not None)

    def _member(self, kind: str, meta: Any, c: list[Any], **kw: Any) -> ast.Member:
        params = c[1] if len(c) > 1 and c[1] is not None else ()
        return ast.Member(kind, self._ident(c[0]), tuple(params), _span(self.path, meta), **kw)

    @v_args(meta=True)
    def command(self, meta: Any, c: list[Any]) -> ast.Member:
        return self._member("command", meta, c)

    @v_args(meta=True)
    def query(self, meta: Any, c: list[Any]) -> ast.Member:
        return self._member("query", meta, c)

    @v_args(meta=True)
    def service(self, meta: Any, c: list[Any]) -> ast.Member:
        return self._member("service", meta, c, results=tuple(c[2]))

    @v_args(meta=True)
    def signal(self, meta: Any, c: list[Any]) -> list[ast.Member]:
        return [ast.Member("signal", self._ident(t), (), _tspan(self.path, t)) for t in c
                if t is not None]

    @v_args(meta=True)
    def law(self, meta: Any, c: list[Any]) -> ast.Member:
        return self._member("law", meta, c, axis=str(c[2]))

    @v_args(meta=True)
    def observable(self, meta: Any, c: list[Any]) -> ast.Member:
        return self._member("observable", meta, c, unit=str(c[2]))

    def unit(self, c: list[Token]) -> str:
        return str(c[0])

    def extends(self, c: list[Token]) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(t) for t in c)

    @v_args(meta=True)
    def interface(self, meta: Any, c: list[Any]) -> ast.Interface:
        members: list[ast.Member] = []
        for m in c[2:]:
            members.extend(m if isinstance(m, list) else [m])
        return ast.Interface(self._ident(c[0]), c[1] or (), tuple(members), _span(self.path, meta))

    # -- automata
    def number(self, c: list[Token]) -> ast.Number:
        return ast.Number(float(c[0]), str(c[0]), _tspan(self.path, c[0]))

    @v_args(meta=True)
    def param(self, meta: Any, c: list[Any]) -> ast.Param:
        return ast.Param(self._ident(c[0]), c[1], c[2], _span(self.path, meta))

    def var_decl(self, c: list[Token]) -> list[ast.Ident]:
        return [self._leader(t) for t in c]

    def _leader(self, tok: Token) -> ast.Ident:
        span = _tspan(self.path, tok)
        text = str(tok)
        if text.rstrip("'") in RESERVED:
            raise SyntaxProblem("E0007", f"`{text}` is reserved and cannot be a leader variable", span)
        return ast.Ident(text, span)

    @v_args(meta=True)
    def reset(self, meta: Any, c: list[Any]) -> ast.Reset:
        src = c[1] if isinstance(c[1], ast.Ident) else self._leader(c[1])
        return ast.Reset(self._leader(c[0]), src, _span(self.path, meta))

    def source_name(self, c: list[Token]) -> ast.Ident:
        return self._ident(c[0])

    @v_args(meta=True)
    def initial(self, meta: Any, c: list[Any]) -> ast.Initial:
        return ast.Initial(self._ident(c[0]), tuple(r for r in c[1:] if r is not None),
                           _span(self.path, meta))

    @v_args(meta=True)
    def flow(self, meta: Any, c: list[Any]) -> ast.Flow:
        var_tok = c[0]
        var = ast.Ident(str(var_tok)[:-1], _tspan(self.path, var_tok))
        return ast.Flow(var, self._ident(c[1]), tuple(c[2] or ()), _span(self.path, meta))

    def law_args(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return tuple(self._leader(t) for t in c if t is not None)

    @v_args(meta=True)
    def emit(self, meta: Any, c: list[Token]) -> ast.Emit:
        return ast.Emit(self._ident(c[0]), _span(self.path, meta))

    def on_trigger(self, c: list[Any]) -> tuple[ast.Ident, Any]:
        return (self._ident(c[0]), c[1])

    def when_trigger(self, c: list[Any]) -> tuple[None, Any]:
        return (None, c[0])

    def goto_mode(self, c: list[Token]) -> tuple[ast.Ident, bool]:
        return (self._ident(c[0]), False)

    def become(self, c: list[Token]) -> tuple[ast.Ident, bool]:
        return (self._ident(c[0]), True)

    def priority(self, c: list[Token]) -> int:
        return int(c[0])

    @v_args(meta=True)
    def transition(self, meta: Any, c: list[Any]) -> ast.Transition:
        signal, guard = c[0]
        c = [x for x in c if x is not None]
        actions = [a for a in c[1:] if isinstance(a, (ast.Reset, ast.Emit))]
        target, become = next(a for a in c[1:] if isinstance(a, tuple))
        prio = c[-1] if isinstance(c[-1], int) and not isinstance(c[-1], bool) else None
        return ast.Transition(signal, guard,
                              tuple(a for a in actions if isinstance(a, ast.Reset)),
                              tuple(a for a in actions if isinstance(a, ast.Emit)),
                              target, become, prio, _span(self.path, meta))

    @v_args(meta=True)
    def mode(self, meta: Any, c: list[Any]) -> ast.Mode:
        flows = tuple(i for i in c[1:] if isinstance(i, ast.Flow))
        trans = tuple(i for i in c[1:] if isinstance(i, ast.Transition))
        return ast.Mode(self._ident(c[0]), flows, trans, _span(self.path, meta))

    @v_args(meta=True)
    def automaton(self, meta: Any, c: list[Any]) -> ast.Automaton:
        params = tuple(i for i in c[1:] if isinstance(i, ast.Param))
        variables: list[ast.Ident] = []
        for i in c[1:]:
            if isinstance(i, list):
                variables.extend(i)
        initials = [i for i in c[1:] if isinstance(i, ast.Initial)]
        if len(initials) > 1:
            raise SyntaxProblem("E0008", "an automaton has one `initial` declaration",
                                initials[1].span)
        modes = tuple(i for i in c[1:] if isinstance(i, ast.Mode))
        return ast.Automaton(self._ident(c[0]), params, tuple(variables),
                             initials[0] if initials else None, modes, _span(self.path, meta))

    # -- guards and expressions
    @v_args(meta=True)
    def comparison(self, meta: Any, c: list[Any]) -> ast.Compare:
        return self._nest(ast.Compare(str(c[1]), c[0], c[2], _span(self.path, meta)), c[0], c[2])

    @v_args(meta=True)
    def guard_or(self, meta: Any, c: list[Any]) -> ast.BoolOp:
        return self._nest(ast.BoolOp("or", tuple(c), _span(self.path, meta)), *c)

    @v_args(meta=True)
    def guard_and(self, meta: Any, c: list[Any]) -> ast.BoolOp:
        return self._nest(ast.BoolOp("and", tuple(c), _span(self.path, meta)), *c)

    @v_args(meta=True)
    def g_not(self, meta: Any, c: list[Any]) -> ast.Not:
        return self._nest(ast.Not(c[0], _span(self.path, meta)), c[0])

    def e_number(self, c: list[Any]) -> ast.Number:
        return c[0]

    def e_name(self, c: list[Token]) -> ast.Name:
        ident = self._ident(c[0])
        return ast.Name(ident, ident.span)

    @v_args(meta=True)
    def e_call(self, meta: Any, c: list[Any]) -> ast.ObsCall:
        args = tuple(self._leader(t) for t in c[1:] if t is not None)
        return ast.ObsCall(self._ident(c[0]), args, _span(self.path, meta))

    @v_args(meta=True)
    def e_abs(self, meta: Any, c: list[Any]) -> ast.Abs:
        return self._nest(ast.Abs(c[0], _span(self.path, meta)), c[0])

    @v_args(meta=True)
    def neg(self, meta: Any, c: list[Any]) -> ast.Neg:
        return self._nest(ast.Neg(c[0], _span(self.path, meta)), c[0])

    def _bin(self, op: str, meta: Any, c: list[Any]) -> ast.BinOp:
        return self._nest(ast.BinOp(op, c[0], c[1], _span(self.path, meta)), c[0], c[1])

    @v_args(meta=True)
    def add(self, meta: Any, c: list[Any]) -> ast.BinOp:
        return self._bin("+", meta, c)

    @v_args(meta=True)
    def sub(self, meta: Any, c: list[Any]) -> ast.BinOp:
        return self._bin("-", meta, c)

    @v_args(meta=True)
    def mul(self, meta: Any, c: list[Any]) -> ast.BinOp:
        return self._bin("*", meta, c)

    # -- roles, imports, file
    @v_args(meta=True)
    def role(self, meta: Any, c: list[Token]) -> ast.Role:
        return ast.Role(self._ident(c[0]), self._ident(c[1]), _span(self.path, meta))

    @v_args(meta=True)
    def import_(self, meta: Any, c: list[Token]) -> ast.Import:
        return ast.Import(str(c[0])[1:-1], _span(self.path, meta))

    def start(self, c: list[Any]) -> tuple[Any, ...]:
        return tuple(c)


# ------------------------------------------------------------ error recovery

# Where parsing may resume: a definition head `Name(...) =` or `Name =` at the
# start of a line, a top-level declaration keyword, or a closing brace.
_SYNC = re.compile(
    r"^[ \t]*(?:[A-Z][A-Za-z0-9_]*[ \t]*(?:\([^()\n]*\))?[ \t]*=(?!>)"
    r"|(?:behavior|interface|automaton|role|import|mode)\b|\})",
    re.MULTILINE,
)


def _offset(text: str, line: int, column: int, line_starts: list[int]) -> int:
    if line - 1 >= len(line_starts):
        return len(text)
    return min(line_starts[line - 1] + column - 1, len(text))


def _blank(text: str, start: int, end: int) -> str:
    """Replace text[start:end] with spaces, keeping line breaks (so positions hold)."""
    chunk = re.sub(r"[^\n]", " ", text[start:end])
    return text[:start] + chunk + text[end:]


def _error_message(e: UnexpectedInput, text: str) -> tuple[str, str]:
    if isinstance(e, UnexpectedCharacters):
        ch = text[e.pos_in_stream] if e.pos_in_stream < len(text) else ""
        shown = repr(ch)[1:-1] if ch.isprintable() and ch != " " else f"U+{ord(ch):04X}" if ch else "end of file"
        return "E0002", f"unexpected character `{shown}`; expected {describe_expected(e.allowed or ())}"
    if isinstance(e, UnexpectedEOF):
        return "E0003", f"the file ends too early; expected {describe_expected(e.expected)}"
    assert isinstance(e, UnexpectedToken)
    tok = e.token
    if tok.type == "$END":
        return "E0003", f"the file ends too early; expected {describe_expected(e.expected)}"
    shown = str(tok)
    if len(shown) > 40:
        shown = shown[:37] + "..."
    return "E0001", f"unexpected `{shown}`; expected {describe_expected(e.expected)}"


def _error_span(e: UnexpectedInput, path: str, text: str) -> Span:
    if isinstance(e, UnexpectedToken) and e.token.type != "$END":
        return _tspan(path, e.token)
    line = getattr(e, "line", None) or 1
    col = getattr(e, "column", None) or 1
    if line < 1 or col < 1:
        lines = text.splitlines() or [""]
        line, col = len(lines), len(lines[-1]) + 1
    return Span(path, line, col, line, col + 1)


def parse(text: str, path: str, diags: Diagnostics) -> ast.Spec:
    """Parse a whole spec, reporting every syntax error; returns what could be read."""
    parser = _lark()
    line_starts = [0] + [m.end() for m in re.finditer(r"\n", text)]
    attempts = 0
    seen: set[tuple[int, int]] = set()
    while True:
        try:
            tree = parser.parse(text)
            items = _ToAst(path).transform(tree)
            return _flatten(path, items)
        except UnexpectedInput as e:
            code, message = _error_message(e, text)
            span = _error_span(e, path, text)
            if (span.line, span.column) not in seen:
                diags.error(code, message, span)
                seen.add((span.line, span.column))
            err_at = _offset(text, span.line, span.column, line_starts)
        except VisitError as e:  # raised by a transformer callback
            inner = e.orig_exc
            if not isinstance(inner, SyntaxProblem):
                raise
            diags.error(inner.code, inner.message, inner.span)
            span = inner.span
            err_at = _offset(text, span.line, span.column, line_starts)
        except SyntaxProblem as inner:
            diags.error(inner.code, inner.message, inner.span)
            span = inner.span
            err_at = _offset(text, span.line, span.column, line_starts)
        attempts += 1
        if attempts >= MAX_SYNTAX_ERRORS:
            return ast.Spec(path, ())
        text = _resync(text, err_at)
        if text is None:
            return ast.Spec(path, ())


def _resync(text: str, err_at: int) -> str | None:
    """Blank out the declaration around ``err_at`` so that parsing can go on."""
    starts = [m.start() for m in _SYNC.finditer(text)]
    before = [s for s in starts if s < err_at] or [s for s in starts if s <= err_at]
    after = [s for s in starts if s > err_at]
    start = before[-1] if before else 0
    end = after[0] if after else len(text)
    if end <= start or text[start:end].strip() == "":
        return None
    return _blank(text, start, end)


def _flatten(path: str, items: Iterable[Any]) -> ast.Spec:
    return ast.Spec(path, tuple(items))

