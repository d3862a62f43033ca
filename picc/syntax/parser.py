"""Text to AST.  The only module that touches lark.

``parse(text, path, diags)`` returns a :class:`~picc.syntax.ast.Spec` and adds
every syntax error it finds to ``diags``.  After an error the parser resumes
at the next definition or declaration (the part in error is skipped), so one
run reports every broken definition rather than only the first.
"""

from __future__ import annotations

import gc
import re
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from functools import lru_cache
from importlib import resources
from typing import Any

from lark import Lark, Token
from lark.exceptions import (
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)

from picc.diagnostics import Diagnostics, Span, normalize_line_ends, split_lines
from picc.syntax import ast

RESERVED = frozenset({"True", "False", "T", "F", "new", "tau", "after", "behavior"})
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
    "AFTER": "`after`",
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
    "NEXT_DEFINITION": "the next definition",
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


def build_parser(name: str, transformer: Any = None, **options: Any) -> Lark:
    """The grammar's LALR parser with ``options``, its tables from picc's cache.

    Lark's analysis of the grammar (the LALR tables, the contextual lexers and
    their checks for colliding terminals) costs a quarter to half a second of
    CPU; a process that parses one spec, as a campaign's worker or `picc
    simulate` does, would spend more on it than on the parse.  It is made
    once per grammar, lark version and options, and kept in picc's cache
    folder (:func:`picc.paths.cache_root`, beside the compiled controllers):
    lark's own cache file, which it loads in a few milliseconds, checks
    against the grammar's hash and builds anew when it differs or is damaged.
    Processes that start together (a campaign's workers) take turns on it
    under a lock on ``parsers/.lock``, so none reads a file another is
    writing.  With no writable cache folder the parser is built in memory.
    ``transformer`` is attached after loading: it is not part of the file."""
    import hashlib

    import lark

    from picc.paths import cache_root

    grammar = _grammar()
    key = hashlib.sha256("\0".join(
        [grammar, lark.__version__, repr(sorted(options.items()))]).encode()).hexdigest()[:16]
    folder = cache_root() / "parsers"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = open(folder / ".lock", "ab")          # noqa: SIM115 - held across the build
    except OSError:
        return Lark(grammar, transformer=transformer, **options)
    with lock:
        try:
            import fcntl
        except ImportError:                          # no POSIX locks: lark's checks remain
            fcntl = None  # type: ignore[assignment]
        if fcntl is not None:
            # released when the file is closed; where locks fail (a network
            # file system without them) lark's own checks remain
            with suppress(OSError):
                fcntl.flock(lock, fcntl.LOCK_EX)
        # lark writes the file after building (and says nothing if it cannot)
        return Lark(grammar, cache=str(folder / f"{name}-{key}.lark"),
                    transformer=transformer, **options)


@lru_cache(maxsize=1)
def _lark() -> tuple[Lark, _ToAst]:
    """The parser with the AST builder embedded (one per process; see :data:`_LOCK`)."""
    builder = _ToAst()
    return build_parser("spec", builder, parser="lalr", lexer="contextual",
                        maybe_placeholders=True), builder


_LOCK = threading.Lock()   # the embedded builder holds the path of the file being parsed


@lru_cache(maxsize=1)
def bare_lark() -> Lark:
    """The grammar with no transformer: lark's own parse tree (for benchmarks)."""
    return build_parser("bare", parser="lalr", lexer="contextual")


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
#
# The transformer runs *inside* the LALR parser (lark's embedded transformer):
# each rule's callback builds its AST node as soon as the rule is reduced, so
# no lark tree is ever built.  Embedded callbacks get no position metadata;
# spans come from the children (tokens and already-built nodes).  Anonymous
# keyword tokens are not among the children, so a span starts at its first
# named token or node: ``'x<y>`` starts at ``x``, ``(new x) P`` at ``new``.


def _tspan(path: str, tok: Token) -> Span:
    line = tok.line or 1
    col = tok.column or 1
    return Span(path, line, col, tok.end_line or line, tok.end_column or col + len(tok))


def _start(x: Any) -> tuple[int, int] | None:
    if x is None:
        return None
    if isinstance(x, Token):
        return (x.line or 1, x.column or 1)
    sp = getattr(x, "span", None)
    if isinstance(sp, Span):
        return (sp.line, sp.column)
    if isinstance(x, (list, tuple)):
        for y in x:
            p = _start(y)
            if p is not None:
                return p
    return None


def _end(x: Any) -> tuple[int, int] | None:
    if x is None:
        return None
    if isinstance(x, Token):
        return (x.end_line or x.line or 1, x.end_column or (x.column or 1) + len(x))
    sp = getattr(x, "span", None)
    if isinstance(sp, Span):
        return (sp.end_line, sp.end_column)
    if isinstance(x, (list, tuple)):
        for y in reversed(x):
            p = _end(y)
            if p is not None:
                return p
    return None


class _ToAst:
    """Callbacks named after the grammar's rules; each returns an AST node.

    One instance serves every parse (lark binds the callbacks once); ``path``
    is set per parse under :data:`_LOCK`.
    """

    def __init__(self) -> None:
        self.path = "<input>"
        self.depth: dict[int, int] = {}
        # problems that do not stop the parse (too long, reserved, two initials)
        self.problems: list[SyntaxProblem] = []

    # -- helpers
    def _span(self, c: Any) -> Span:
        s = _start(c) or (1, 1)
        e = _end(c) or s
        return Span(self.path, s[0], s[1], e[0], e[1])

    def _ident(self, tok: Token) -> ast.Ident:
        text = str(tok)
        span = _tspan(self.path, tok)
        if len(text) > MAX_IDENT:
            self.problems.append(SyntaxProblem(
                "E0006", f"identifier is {len(text)} characters long; picc accepts at most "
                f"{MAX_IDENT}", span))
        elif text in RESERVED:
            self.problems.append(SyntaxProblem(
                "E0007", f"`{text}` is reserved and cannot be used as a "
                f"{'process name' if text[0].isupper() else 'name'}", span))
        return ast.Ident(text, span)

    def _nest(self, node: Any, *children: Any) -> Any:
        get = self.depth.get
        d = 1
        for ch in children:
            k = get(id(ch), 1) + 1
            d = max(d, k)
        if d > MAX_DEPTH:
            raise SyntaxProblem("E0005", f"nested more than {MAX_DEPTH} levels deep; "
                                "split the process into smaller definitions", node.span)
        self.depth[id(node)] = d
        return node

    def _nest1(self, node: Any, child: Any) -> Any:
        d = self.depth.get(id(child), 1) + 1
        if d > MAX_DEPTH:
            raise SyntaxProblem("E0005", f"nested more than {MAX_DEPTH} levels deep; "
                                "split the process into smaller definitions", node.span)
        self.depth[id(node)] = d
        return node

    def _names(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(t) for t in c if t is not None)

    # -- values
    def name_value(self, c: list[Token]) -> ast.Ident:
        return self._ident(c[0])

    def true_value(self, c: list[Token]) -> ast.Const:
        return ast.Const(True, _tspan(self.path, c[0]))

    def false_value(self, c: list[Token]) -> ast.Const:
        return ast.Const(False, _tspan(self.path, c[0]))

    # -- prefixes
    def output(self, c: list[Any]) -> ast.Output:
        chan = self._ident(c[0])
        objs = c[1] or ()
        span = chan.span if not objs else chan.span.to(objs[-1].span)
        return ast.Output(chan, objs, span)

    def out_objects(self, c: list[Any]) -> tuple[Any, ...]:
        return tuple(v for v in c if v is not None)

    def input(self, c: list[Any]) -> ast.Input:
        chan = self._ident(c[0])
        binders = c[1] or ()
        span = chan.span if not binders else chan.span.to(binders[-1].span)
        return ast.Input(chan, binders, span)

    def in_binders(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return self._names(c)

    def tau(self, c: list[Token]) -> ast.Tau:
        return ast.Tau(_tspan(self.path, c[0]))

    def after(self, c: list[Any]) -> ast.After:
        seconds, text, tok = c[1]
        return ast.After(seconds, text, _tspan(self.path, c[0]).to(_tspan(self.path, tok)))

    def after_number(self, c: list[Token]) -> tuple[float | None, str, Token]:
        return (float(c[0]), str(c[0]), c[0])

    def after_negative(self, c: list[Token]) -> tuple[float, str, Token]:
        return (-float(c[0]), "-" + str(c[0]), c[0])

    def after_name(self, c: list[Token]) -> tuple[None, str, Token]:
        return (None, str(c[0]), c[0])

    # -- processes
    def seq(self, c: list[Any]) -> ast.Seq:
        p, body = c
        return self._nest1(ast.Seq(p, body, p.span.to(body.span)), body)

    def last(self, c: list[Any]) -> ast.Seq:
        p = c[0]
        s = p.span
        end = Span(self.path, s.end_line, s.end_column, s.end_line, s.end_column)
        return ast.Seq(p, ast.Nil(end, implicit=True), s)

    def repl(self, c: list[Any]) -> ast.Repl:
        body = c[0]
        return self._nest1(ast.Repl(body, body.span), body)

    def restrict(self, c: list[Any]) -> ast.Restrict:
        names = self._names(c[1:-1])
        body = c[-1]
        return self._nest1(ast.Restrict(names, body, _tspan(self.path, c[0]).to(body.span)), body)

    def match(self, c: list[Any]) -> ast.Match:
        subject = self._ident(c[0])
        arms = tuple(a for a in c[1:] if isinstance(a, ast.Arm))
        span = subject.span.to(arms[-1].span) if arms else subject.span
        return self._nest(ast.Match(subject, arms, span), *arms)

    def arm(self, c: list[Any]) -> ast.Arm:
        pattern, body = c
        span = pattern.span.to(body.span)
        if isinstance(pattern, ast.Ident) and pattern.text == "_":
            pattern = None
        return self._nest1(ast.Arm(pattern, body, span), body)

    def nil(self, c: list[Any]) -> ast.Nil:
        return ast.Nil(_tspan(self.path, c[0]))

    def call(self, c: list[Any]) -> ast.Call:
        name = self._ident(c[0])
        args = c[1]
        if args is None:
            return ast.Call(name, (), name.span)
        span = name.span.to(args[-1].span) if args else name.span
        return ast.Call(name, args, span, has_parens=True)

    def call_args(self, c: list[Any]) -> tuple[Any, ...]:
        return tuple(v for v in c if v is not None)

    def par(self, c: list[Any]) -> ast.Par:
        parts = tuple(p for p in c if not isinstance(p, Token))
        return self._nest(ast.Par(parts, parts[0].span.to(parts[-1].span)), *parts)

    def choice(self, c: list[Any]) -> ast.Choice:
        branches = tuple(c)
        return self._nest(ast.Choice(branches, branches[0].span.to(branches[-1].span)), *branches)

    # -- behaviors
    def definition(self, c: list[Any]) -> ast.Definition:
        name = self._ident(c[0])
        params = c[1]
        body = c[2]
        return ast.Definition(name, params if params is not None else (), body,
                              name.span.to(body.span), has_parens=params is not None)

    def def_params(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return self._names(c)

    def behavior(self, c: list[Any]) -> ast.Behavior:
        name = self._ident(c[0])
        defs = tuple(c[1:])
        span = name.span.to(defs[-1].span) if defs else name.span
        return ast.Behavior(name, defs, span)

    # -- interfaces
    def type_list(self, c: list[Any]) -> tuple[str, ...]:
        return tuple(str(t) for t in c if t is not None)

    def _member(self, kind: str, c: list[Any], **kw: Any) -> ast.Member:
        params = c[1] if len(c) > 1 and c[1] is not None else ()
        return ast.Member(kind, self._ident(c[0]), tuple(params), self._span(c), **kw)

    def command(self, c: list[Any]) -> ast.Member:
        return self._member("command", c)

    def query(self, c: list[Any]) -> ast.Member:
        return self._member("query", c)

    def service(self, c: list[Any]) -> ast.Member:
        return self._member("service", c, results=tuple(c[2]))

    def signal(self, c: list[Any]) -> list[ast.Member]:
        return [ast.Member("signal", self._ident(t), (), _tspan(self.path, t)) for t in c
                if t is not None]

    def law(self, c: list[Any]) -> ast.Member:
        return self._member("law", c, axis=str(c[2]))

    def observable(self, c: list[Any]) -> ast.Member:
        return self._member("observable", c, unit=str(c[2]))

    def unit(self, c: list[Token]) -> str:
        return str(c[0])

    def extends(self, c: list[Token]) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(t) for t in c)

    def interface(self, c: list[Any]) -> ast.Interface:
        members: list[ast.Member] = []
        for m in c[2:]:
            members.extend(m if isinstance(m, list) else [m])
        return ast.Interface(self._ident(c[0]), c[1] or (), tuple(members), self._span(c))

    # -- automata
    def number(self, c: list[Token]) -> ast.Number:
        return ast.Number(float(c[0]), str(c[0]), _tspan(self.path, c[0]))

    def param(self, c: list[Any]) -> ast.Param:
        return ast.Param(self._ident(c[0]), c[1], c[2], self._span(c))

    def var_decl(self, c: list[Token]) -> list[ast.Ident]:
        return [self._leader(t) for t in c]

    def _leader(self, tok: Token) -> ast.Ident:
        span = _tspan(self.path, tok)
        text = str(tok)
        if len(text) > MAX_IDENT:
            self.problems.append(SyntaxProblem(
                "E0006", f"identifier is {len(text)} characters long; picc accepts at most "
                f"{MAX_IDENT}", span))
        elif text.rstrip("'") in RESERVED:
            self.problems.append(SyntaxProblem(
                "E0007", f"`{text}` is reserved and cannot be a leader variable", span))
        return ast.Ident(text, span)

    def reset(self, c: list[Any]) -> ast.Reset:
        src = c[1] if isinstance(c[1], ast.Ident) else self._leader(c[1])
        return ast.Reset(self._leader(c[0]), src, self._span(c))

    def source_name(self, c: list[Token]) -> ast.Ident:
        return self._ident(c[0])

    def initial(self, c: list[Any]) -> ast.Initial:
        return ast.Initial(self._ident(c[0]), tuple(r for r in c[1:] if r is not None),
                           self._span(c))

    def flow(self, c: list[Any]) -> ast.Flow:
        var_tok = c[0]
        var = ast.Ident(str(var_tok)[:-1], _tspan(self.path, var_tok))
        return ast.Flow(var, self._ident(c[1]), tuple(c[2] or ()), self._span(c))

    def law_args(self, c: list[Any]) -> tuple[ast.Ident, ...]:
        return tuple(self._leader(t) for t in c if t is not None)

    def emit(self, c: list[Token]) -> ast.Emit:
        ident = self._ident(c[0])
        return ast.Emit(ident, ident.span)

    def on_trigger(self, c: list[Any]) -> tuple[ast.Ident, Any]:
        return (self._ident(c[0]), c[1])

    def when_trigger(self, c: list[Any]) -> tuple[None, Any]:
        return (None, c[0])

    def goto_mode(self, c: list[Token]) -> tuple[ast.Ident, bool]:
        return (self._ident(c[0]), False)

    def become(self, c: list[Token]) -> tuple[ast.Ident, bool]:
        return (self._ident(c[0]), True)

    def priority(self, c: list[Token]) -> ast.Number:
        # a Number (not an int) so that the transition's span can reach it
        return ast.Number(float(c[0]), str(c[0]), _tspan(self.path, c[0]))

    def transition(self, c: list[Any]) -> ast.Transition:
        span = self._span(c)
        signal, guard = c[0]
        c = [x for x in c if x is not None]
        actions = [a for a in c[1:] if isinstance(a, (ast.Reset, ast.Emit))]
        target, become = next(a for a in c[1:] if isinstance(a, tuple))
        prio = int(c[-1].text) if isinstance(c[-1], ast.Number) else None   # exact, not via float
        return ast.Transition(signal, guard,
                              tuple(a for a in actions if isinstance(a, ast.Reset)),
                              tuple(a for a in actions if isinstance(a, ast.Emit)),
                              target, become, prio, span)

    def mode(self, c: list[Any]) -> ast.Mode:
        flows = tuple(i for i in c[1:] if isinstance(i, ast.Flow))
        trans = tuple(i for i in c[1:] if isinstance(i, ast.Transition))
        return ast.Mode(self._ident(c[0]), flows, trans, self._span(c))

    def automaton(self, c: list[Any]) -> ast.Automaton:
        params = tuple(i for i in c[1:] if isinstance(i, ast.Param))
        variables: list[ast.Ident] = []
        for i in c[1:]:
            if isinstance(i, list):
                variables.extend(i)
        initials = [i for i in c[1:] if isinstance(i, ast.Initial)]
        modes = tuple(i for i in c[1:] if isinstance(i, ast.Mode))
        return ast.Automaton(self._ident(c[0]), params, tuple(variables),
                             initials[0] if initials else None, modes, self._span(c),
                             more_initials=tuple(initials[1:]))

    # -- guards and expressions
    def comparison(self, c: list[Any]) -> ast.Compare:
        return self._nest(ast.Compare(str(c[1]), c[0], c[2], self._span(c)), c[0], c[2])

    def guard_or(self, c: list[Any]) -> ast.BoolOp:
        return self._nest(ast.BoolOp("or", tuple(c), self._span(c)), *c)

    def guard_and(self, c: list[Any]) -> ast.BoolOp:
        return self._nest(ast.BoolOp("and", tuple(c), self._span(c)), *c)

    def g_not(self, c: list[Any]) -> ast.Not:
        return self._nest(ast.Not(c[0], self._span(c)), c[0])

    def e_number(self, c: list[Any]) -> ast.Number:
        return c[0]

    def e_name(self, c: list[Token]) -> ast.Name:
        ident = self._ident(c[0])
        return ast.Name(ident, ident.span)

    def e_call(self, c: list[Any]) -> ast.ObsCall:
        args = tuple(self._leader(t) for t in c[1:] if t is not None)
        return ast.ObsCall(self._ident(c[0]), args, self._span(c))

    def e_abs(self, c: list[Any]) -> ast.Abs:
        return self._nest(ast.Abs(c[0], self._span(c)), c[0])

    def neg(self, c: list[Any]) -> ast.Neg:
        return self._nest(ast.Neg(c[0], self._span(c)), c[0])

    def _bin(self, op: str, c: list[Any]) -> ast.BinOp:
        return self._nest(ast.BinOp(op, c[0], c[1], self._span(c)), c[0], c[1])

    def add(self, c: list[Any]) -> ast.BinOp:
        return self._bin("+", c)

    def sub(self, c: list[Any]) -> ast.BinOp:
        return self._bin("-", c)

    def mul(self, c: list[Any]) -> ast.BinOp:
        return self._bin("*", c)

    # -- roles, imports, file
    def role(self, c: list[Token]) -> ast.Role:
        return ast.Role(self._ident(c[0]), self._ident(c[1]), self._span(c))

    def import_(self, c: list[Token]) -> ast.Import:
        return ast.Import(str(c[0])[1:-1], _tspan(self.path, c[0]))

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
        pos = e.pos_in_stream or 0
        ch = text[pos] if pos < len(text) else ""
        shown = repr(ch)[1:-1] if ch.isprintable() and ch != " " else f"U+{ord(ch):04X}" if ch else "end of file"
        return "E0002", f"unexpected character `{shown}`; expected {describe_expected(_expected(e))}"
    if isinstance(e, UnexpectedEOF):
        return "E0003", f"the file ends too early; expected {describe_expected(_expected(e))}"
    assert isinstance(e, UnexpectedToken)
    tok = e.token
    if tok.type == "$END":
        return "E0003", f"the file ends too early; expected {describe_expected(_expected(e))}"
    shown = str(tok)
    if len(shown) > 40:
        shown = shown[:37] + "..."
    return "E0001", f"unexpected `{shown}`; expected {describe_expected(_expected(e))}"


def _error_span(e: UnexpectedInput, path: str, text: str) -> Span:
    if isinstance(e, UnexpectedToken) and e.token.type != "$END":
        return _tspan(path, e.token)
    line = getattr(e, "line", None) or 1
    col = getattr(e, "column", None) or 1
    if line < 1 or col < 1:
        lines = split_lines(text) or [""]
        line, col = len(lines), len(lines[-1]) + 1
    return Span(path, line, col, line, col + 1)


@contextmanager
def no_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector.  Parsing allocates millions of small
    objects, none of them in a reference cycle, and every full collection would
    traverse all of them: with the collector on, a large spec takes about twice
    as long.  Reference counting still frees everything."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def parse(text: str, path: str, diags: Diagnostics) -> ast.Spec:
    """Parse a whole spec, reporting every syntax error; returns what could be read."""
    text = normalize_line_ends(text)     # one line-splitting rule: picc.diagnostics.LINE_END
    with _LOCK, no_gc():
        parser, builder = _lark()
        builder.path = path
        try:
            spec = _parse_locked(parser, builder, text, path, diags)
        finally:
            builder.depth = {}
            builder.problems = []
    if not spec.items and not _COMMENT.sub("", text).strip():
        diags.error("E0011", "the file is empty: a spec declares at least one behavior, "
                    "interface, automaton, role or import", Span(path, 1, 1, 1, 1))
    return spec


# Every attempt re-parses the whole text; stop once this many characters have
# been parsed in total, so that a huge file full of errors cannot take minutes.
_PARSE_BUDGET = 32_000_000


def _parse_locked(parser: Lark, builder: _ToAst, text: str, path: str,
                  diags: Diagnostics) -> ast.Spec:
    line_starts = [0] + [m.end() for m in re.finditer(r"\n", text)]
    last_line = split_lines(text)[-1] if text else ""
    n_lines = max(len(split_lines(text)), 1)

    def inside(span: Span) -> Span:
        """``span``, moved to the end of the file if it lies past it (recovery
        appends closing braces: nothing may point at them)."""
        if span.line < n_lines or span.line == n_lines and span.column <= len(last_line) + 1:
            return span
        col = len(last_line) + 1
        return Span(span.path, n_lines, col, n_lines, col + 1)

    max_attempts = max(3, min(MAX_SYNTAX_ERRORS, _PARSE_BUDGET // max(len(text), 1)))
    attempts = 0
    seen: set[tuple[str, int, int]] = set()
    ended_early = False

    def report(code: str, message: str, span: Span) -> None:
        nonlocal ended_early
        span = inside(span)
        if code == "E0003":          # the file ends once: one such error is enough
            if ended_early:
                return
            ended_early = True
        if (code, span.line, span.column) not in seen:
            seen.add((code, span.line, span.column))
            diags.error(code, message, span)

    def flush() -> None:
        for p in builder.problems:
            report(p.code, p.message, p.span)
        builder.problems = []

    while True:
        builder.depth = {}
        builder.problems = []
        region: tuple[int, int] | None = None
        try:
            spec = _flatten(path, parser.parse(text))  # type: ignore[arg-type]
            flush()
            return spec
        except UnexpectedInput as e:
            flush()
            if _ends_early(e) and "RBRACE" in _expected(e) and not text.rstrip().endswith("}"):
                # a block left open at the end of the file: close it and go on
                report("E0003", f"the file ends too early; expected {describe_expected(_expected(e))}",
                       _error_span(e, path, text))
                text = text + "\n}"
                attempts += 1
                if attempts >= max_attempts:
                    return ast.Spec(path, ())
                continue
            unfinished = _unfinished_definition(e, parser, builder, text, path)
            if unfinished is not None:
                code, message, span, region = unfinished
            else:
                code, message = _error_message(e, text)
                span = _error_span(e, path, text)
            report(code, message, span)
        except VisitError as e:  # a callback's exception, wrapped by lark
            inner = e.orig_exc
            if not isinstance(inner, SyntaxProblem):
                raise
            flush()
            span = inner.span
            report(inner.code, inner.message, span)
        except SyntaxProblem as inner:
            flush()
            span = inner.span
            if inner.code == "E0005":
                # the node that overflowed lies deep inside; name the definition
                head = _definition_name(text, _offset(text, span.line, span.column, line_starts),
                                        path, line_starts)
                if head is not None:
                    name, head_span = head
                    region = _region(text, _offset(text, span.line, span.column, line_starts))
                    span = head_span
                    inner = SyntaxProblem("E0005", f"`{name}` nests more than {MAX_DEPTH} "
                                          "levels deep; split it into smaller definitions", span)
            report(inner.code, inner.message, span)
        attempts += 1
        if attempts >= max_attempts:
            diags.error("E0009", f"too many syntax errors ({attempts}); the rest of the "
                        "file was not read", inside(span))
            return ast.Spec(path, ())
        if region is None:
            region = _region(text, _offset(text, span.line, span.column, line_starts))
        if region is None or text[region[0]:region[1]].strip() == "":
            return ast.Spec(path, ())
        text = _blank(text, *region)


_HEAD = re.compile(r"[ \t]*([A-Z][A-Za-z0-9_]*)[ \t]*(?:\([^()\n]*\))?[ \t]*=(?!>)")


def _definition_name(text: str, at: int, path: str,
                     line_starts: list[int]) -> tuple[str, Span] | None:
    """The name of the definition whose text contains offset ``at``, if any."""
    starts = [m.start() for m in _SYNC.finditer(text, 0, at + 1)]
    if not starts:
        return None
    m = _HEAD.match(text, starts[-1])
    if m is None:
        return None
    pos = m.start(1)
    line = text.count("\n", 0, pos) + 1
    col = pos - line_starts[line - 1] + 1
    return m.group(1), Span(path, line, col, line, col + len(m.group(1)))


def _expected(e: UnexpectedInput) -> set[str]:
    """The terminals that can really come next.  LALR's own list (``expected``)
    includes lookaheads of default reductions that the parse could not in
    fact shift; the interactive parser's ``accepts()`` simulates each one."""
    ip = getattr(e, "interactive_parser", None)
    found: set[str] = set()
    if ip is not None:
        try:
            found = set(ip.accepts())
        except Exception:  # noqa: BLE001 -- fall back to lark's list
            found = set()
    if not found:
        found = set(getattr(e, "expected", None) or getattr(e, "allowed", None) or ())
    if "PNAME" in found and "RBRACE" in found:
        # inside a behavior, a process name here starts the next definition
        found.discard("PNAME")
        found.add("NEXT_DEFINITION")
    return found


def _ends_early(e: UnexpectedInput) -> bool:
    return isinstance(e, UnexpectedEOF) or (isinstance(e, UnexpectedToken) and e.token.type == "$END")


def _region(text: str, err_at: int) -> tuple[int, int] | None:
    """The declaration around ``err_at``: from the last resynchronisation point
    before it to the next one at or after it."""
    starts = [m.start() for m in _SYNC.finditer(text)]
    before = [s for s in starts if s < err_at]
    start = before[-1] if before else 0
    after = [s for s in starts if s >= err_at and s > start]
    end = after[0] if after else len(text)
    if end <= start:
        return None
    return start, end


_COMMENT = re.compile(r"#[^\n]*")


def _unfinished_definition(e: UnexpectedInput, parser: Lark, builder: _ToAst, text: str,
                           path: str) -> tuple[str, str, Span, tuple[int, int]] | None:
    """An unexpected ``=`` of a definition head means the definition *before* it
    is unfinished (``B = 'y .`` then ``C = 0`` reads as ``B = 'y . C`` and stops at
    ``=``).  Report that at the end of the unfinished definition, with what it
    lacks, and skip that definition rather than the sound one after it."""
    if not isinstance(e, UnexpectedToken) or str(e.token) != "=" or e.token.start_pos is None:
        return None
    eq = e.token.start_pos
    line_start = text.rfind("\n", 0, eq) + 1
    m = _SYNC.match(text, line_start)
    if m is None or m.end() != eq + 1:
        return None
    head = line_start
    before = [s.start() for s in _SYNC.finditer(text, 0, head) if s.start() < head]
    prev = before[-1] if before else 0
    # what did the unfinished definition lack?  Parse the text up to the head.
    saved = builder.problems
    try:
        parser.parse(text[:head])
        return None
    except UnexpectedInput as sub:
        if not _ends_early(sub):
            return None
        expected = _expected(sub)
    finally:
        builder.depth = {}
        builder.problems = saved
    body = _COMMENT.sub(lambda c: " " * len(c.group()), text[:head]).rstrip()
    if not body:
        return None
    last = len(body) - 1
    line = body.count("\n") + 1
    col = last - (body.rfind("\n") + 1) + 1
    span = Span(path, line, col, line, col + 1)
    message = (f"the definition ends too early: after `{body[last]}` it needs "
               f"{describe_expected(expected)} (the next line starts a new definition)")
    return "E0004", message, span, (prev, head)


def _flatten(path: str, items: Iterable[Any]) -> ast.Spec:
    return ast.Spec(path, tuple(items))
