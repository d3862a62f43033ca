"""Hypothesis strategies: random automata, interfaces and roles as .pi text.

The text parses (no syntax error) but need not check: the round trip is
about printing, not about meaning.
"""
from __future__ import annotations

from hypothesis import strategies as st

LOWER = st.sampled_from(["d_x", "eps_x", "k", "v", "gap"])
LEADER = st.sampled_from(["L", "L'", "M"])
NUM = st.sampled_from(["0", "1", "0.5", "10.0", "2e3", "1.5E-2"])


def expr(depth: int = 2) -> st.SearchStrategy[str]:
    base = st.one_of(NUM, LOWER, st.builds(lambda o, a: f"{o}({a})", st.sampled_from(["dist_x", "dist_y"]), LEADER))
    if depth == 0:
        return base
    sub = expr(depth - 1)
    return st.one_of(
        base,
        st.builds(lambda a, op, b: f"{a} {op} {b}", sub, st.sampled_from(["+", "-", "*"]), sub),
        st.builds(lambda a: f"|{a}|", sub),
        st.builds(lambda a: f"-{a}", base),
        st.builds(lambda a: f"({a})", sub),
    )


def guard(depth: int = 2) -> st.SearchStrategy[str]:
    side = expr()
    cmp = st.builds(lambda a, op, b: f"{a} {op} {b}", side,
                    st.sampled_from(["<", "<=", ">", ">=", "=="]), side)
    if depth == 0:
        return cmp
    sub = guard(depth - 1)
    return st.one_of(cmp,
                     st.builds(lambda a, op, b: f"{a} {op} {b}", sub, st.sampled_from(["and", "or"]), sub),
                     st.builds(lambda a: f"not ({a})", sub),
                     st.builds(lambda a: f"({a})", sub))


EXPR = expr()
GUARD = guard()
GUARD1 = guard(1)
MODES = ["Cruise", "Close", "Far"]
reset = st.builds(lambda a, b: f"{a} := {b}", LEADER, st.sampled_from(["ldr", "L", "L'"]))


@st.composite
def transition(draw) -> str:
    kind = draw(st.integers(0, 2))
    trig = {0: f"on {draw(st.sampled_from(['align_start', 'merge_done']))}",
            1: f"when {draw(GUARD)}",
            2: f"on align_start when {draw(GUARD1)}"}[kind]
    acts = draw(st.lists(st.one_of(reset, st.sampled_from(["align_done", "merge_start"])), max_size=3))
    target = draw(st.one_of(st.sampled_from(MODES), st.just("become OtherHA")))
    prio = draw(st.one_of(st.just(""), st.integers(0, 9).map(lambda n: f" priority {n}")))
    return f"{trig}{' / ' + ', '.join(acts) if acts else ''} -> {target}{prio}"


@st.composite
def automaton(draw) -> str:
    lines = ["automaton CarHA {"]
    for p in draw(st.lists(st.tuples(LOWER, st.sampled_from(["", ": m", ": m/s", ": m/s^2"]), NUM), max_size=3)):
        lines.append(f"    param {p[0]}{p[1]} = {p[2]}")
    vs = draw(st.lists(LEADER, max_size=2, unique=True))
    if vs:
        lines.append("    var " + ", ".join(vs))
    init = draw(st.lists(reset, max_size=2))
    lines.append(f"    initial Cruise{' / ' + ', '.join(init) if init else ''}")
    for m in MODES[: draw(st.integers(1, 3))]:
        lines.append(f"    mode {m} {{")
        lines.append(f"        x' = {draw(st.sampled_from(['g_x', 'f_x(L)', 'f_x()']))}")
        lines.append(f"        y' = {draw(st.sampled_from(['g_y', 'f_y(L)', 'f_y(L, M)']))}")
        for t in draw(st.lists(transition(), max_size=3)):
            lines.append("        " + t)
        lines.append("    }")
    lines.append("}")
    return "\n".join(lines) + "\n"


TYPES = st.sampled_from(["vehicle", "bool", "name"])
tlist = st.lists(TYPES, max_size=2).map(lambda ts: f"({', '.join(ts)})")


@st.composite
def interface(draw) -> str:
    lines = ["interface car" + draw(st.sampled_from(["", " extends vehicle", " extends vehicle, other"])) + " {"]
    names = iter(f"n{i}" for i in range(100))
    for _ in range(draw(st.integers(0, 6))):
        k = draw(st.integers(0, 5))
        n = next(names)
        lines.append("    " + [f"command {n}{draw(st.one_of(st.just(''), tlist))}",
                               f"query {n}{draw(st.one_of(st.just(''), tlist))}",
                               f"service {n}{draw(tlist)} -> {draw(tlist)}",
                               f"signal {n}, {next(names)}",
                               f"law {n}{draw(st.one_of(st.just(''), tlist))} : {draw(st.sampled_from(['longitudinal', 'lateral']))}",
                               f"observable {n}{draw(st.one_of(st.just(''), tlist))} : {draw(st.sampled_from(['m', 'm/s', 's']))}"][k])
    lines.append("}")
    return "\n".join(lines) + "\n"


spec = st.builds(lambda i, a, r: i + a + r, st.one_of(st.just(""), interface()), automaton(),
                 st.sampled_from(["", "role Car : CarHA\n", "role Car : CarHA\nrole Bus : CarHA\n"]))
