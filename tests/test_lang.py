"""SpectRL language: semantics ⟺ compiled graph, robustness soundness, parser and spec files."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spectrl.compile import compile_formula
from spectrl.errors import EmptyRegionError, SpecError
from spectrl.formula import (
    Achieve,
    Atom,
    Conj,
    Disj,
    Ensuring,
    Formula,
    Not,
    Or,
    Predicate,
    Seq,
    format_formula,
    format_predicate,
    meet,
)
from spectrl.graph import AbstractGraph, reach_indices, satisfies_all
from spectrl.parser import parse_formula
from spectrl.regions import Region
from spectrl.semantics import robustness, satisfies
from spectrl.specfile import load_spec, loads_spec

LO, HI = 0.0, 10.0  # random boxes live here; trajectories wander a little outside


# ----------------------------------------------------------------------------- generators
def random_atoms(rng: np.random.Generator, dim: int) -> list[Atom]:
    out = []
    for k in range(int(rng.integers(2, 5))):
        lo = rng.integers(0, 13, size=dim) / 2  # grid of 0.5 in [0, 6]
        size = rng.integers(4, 13, size=dim) / 2  # 2 .. 6
        out.append(Atom(f"r{k}", Region.box(list(lo), list(np.minimum(lo + size, HI)))))
    return out


def random_pred(rng: np.random.Generator, atoms: list[Atom], depth: int = 2) -> Predicate:
    roll = rng.random()
    a = atoms[int(rng.integers(len(atoms)))]
    if depth == 0 or roll < 0.5:
        return a
    if roll < 0.65:
        return Not(a)
    left, right = random_pred(rng, atoms, depth - 1), random_pred(rng, atoms, depth - 1)
    return Conj(left, right) if roll < 0.8 else Disj(left, right)


def random_formula(rng: np.random.Generator, atoms: list[Atom], depth: int = 3) -> Formula:
    roll = rng.random()
    if depth == 0 or roll < 0.3:
        return Achieve(random_pred(rng, atoms, 1))
    if roll < 0.5:
        return Ensuring(random_formula(rng, atoms, depth - 1), random_pred(rng, atoms, 1))
    left, right = random_formula(rng, atoms, depth - 1), random_formula(rng, atoms, depth - 1)
    return Seq(left, right) if roll < 0.8 else Or(left, right)


def choose_branches(f: Formula, rng: np.random.Generator) -> Formula:
    """An or-free formula whose satisfaction implies ``f``'s."""
    if isinstance(f, Achieve):
        return f
    if isinstance(f, Ensuring):
        return Ensuring(choose_branches(f.body, rng), f.pred)
    if isinstance(f, Seq):
        return Seq(choose_branches(f.first, rng), choose_branches(f.second, rng))
    return choose_branches(f.left if rng.random() < 0.5 else f.right, rng)


def entry(f: Formula) -> list[Predicate]:
    """Predicates the first state of an (or-free) ``f`` segment must satisfy."""
    if isinstance(f, Ensuring):
        return [*entry(f.body), f.pred]
    if isinstance(f, Seq):
        return entry(f.first)
    return []


class NoWitness(Exception):
    pass


def point(rng: np.random.Generator, dim: int, preds: list[Predicate]) -> np.ndarray:
    region = Region.box([LO - 1] * dim, [HI + 1] * dim)
    for p in preds:
        region = meet(region, p.denotation)
    try:
        return region.sample(1, rng)[0]
    except EmptyRegionError as exc:
        raise NoWitness from exc


def witness(
    f: Formula, rng: np.random.Generator, dim: int, safe: list[Predicate], last: list[Predicate]
) -> list[np.ndarray]:
    """States forming a segment that satisfies the or-free ``f`` with every state in ``safe`` and
    the completing state in ``last`` — walking the formula, as the completion semantics reads
    it (see spectrl.semantics)."""
    if isinstance(f, Achieve):
        fill = [point(rng, dim, safe) for _ in range(int(rng.integers(0, 3)))]
        return [*fill, point(rng, dim, [*safe, *last, f.pred])]
    if isinstance(f, Ensuring):
        return witness(f.body, rng, dim, [*safe, f.pred], last)
    assert isinstance(f, Seq)
    # the hand-over state completes `first` and starts `second`: it meets both
    head = witness(f.first, rng, dim, safe, entry(f.second))
    return head + witness(f.second, rng, dim, safe, last)


def trajectory(rng: np.random.Generator, f: Formula, dim: int, want_sat: bool) -> np.ndarray:
    if want_sat:
        try:
            states = witness(choose_branches(f, rng), rng, dim, [], [])
            tail = rng.uniform(LO - 1, HI + 1, size=(int(rng.integers(0, 3)), dim))
            return np.vstack([np.array(states), tail])
        except NoWitness:
            pass
    n = int(rng.integers(1, 10))
    return rng.uniform(LO - 1, HI + 1, size=(n, dim))


def reference(f: Formula, Z: np.ndarray) -> bool:
    """The completion semantics transcribed literally (recursive, no tables)."""

    def inside(p: Predicate, k: int) -> bool:
        return bool(p.denotation.contains(Z[k : k + 1])[0])

    @cache
    def seg(g: Formula, i: int, j: int) -> bool:
        if isinstance(g, Achieve):
            return inside(g.pred, j)
        if isinstance(g, Ensuring):
            return seg(g.body, i, j) and all(inside(g.pred, k) for k in range(i, j + 1))
        if isinstance(g, Seq):
            return any(seg(g.first, i, m) and seg(g.second, m, j) for m in range(i, j + 1))
        assert isinstance(g, Or)
        return seg(g.left, i, j) or seg(g.right, i, j)

    return any(seg(f, 0, j) for j in range(len(Z)))


def case(seed: int) -> tuple[Formula, int, np.ndarray, bool]:
    rng = np.random.default_rng(seed)
    dim = 2 if seed % 2 == 0 else 3
    f = random_formula(rng, random_atoms(rng, dim))
    want = bool(rng.random() < 0.5)
    return f, dim, trajectory(rng, f, dim, want), want


# ----------------------------------------------------------------------------- properties
def check(f: Formula, dim: int, Z: np.ndarray) -> bool:
    sat = satisfies(f, Z)
    assert sat == compile_formula(f, dim).satisfies(Z), format_formula(f)
    assert sat == reference(f, Z), format_formula(f)
    if robustness(f, Z) > 0:
        assert sat, format_formula(f)
    return sat


def test_compile_agrees_with_semantics_and_is_exercised() -> None:
    sat_count = witnessed = positive = 0
    n = 240
    for seed in range(n):
        f, dim, Z, want = case(seed)
        sat = check(f, dim, Z)
        sat_count += sat
        positive += robustness(f, Z) > 0
        witnessed += want and sat
    # not vacuous: both sides well represented, and robustness is often positive
    assert sat_count >= 0.3 * n, sat_count
    assert n - sat_count >= 0.3 * n, sat_count
    assert positive >= 0.2 * n, positive
    assert witnessed >= 0.2 * n, witnessed  # the formula walk produces satisfying runs


@settings(max_examples=120, deadline=None)
@given(st.integers(min_value=10_000, max_value=2**31))
def test_compile_agrees_hypothesis(seed: int) -> None:
    f, dim, Z, _ = case(seed)
    check(f, dim, Z)


def step_by_step(g: AbstractGraph, Z: np.ndarray) -> dict[str, np.ndarray]:
    """The monitor's reach sets, one time step at a time (what the vectorised scan replaced)."""
    inside = {v: r.contains(Z) for v, r in g.vertices.items()}
    R = {v: np.zeros(len(Z), dtype=bool) for v in g.vertices}
    R[g.source][0] = bool(inside[g.source][0])
    for u in g.topological_order() or []:
        for v in g.successors(u):
            safe, active = g.edges[(u, v)].contains(Z), False
            for t in range(len(Z)):
                active = bool(R[u][t]) or (active and bool(safe[t - 1]))
                R[v][t] |= active and bool(inside[v][t])
    return R


def test_the_monitor_reach_sets_match_a_step_by_step_scan() -> None:
    for seed in range(120):
        f, dim, Z, _ = case(seed)
        g = compile_formula(f, dim)
        R, _ = reach_indices(g, Z)
        want = step_by_step(g, Z)
        assert all(np.array_equal(R[v], want[v]) for v in g.vertices), format_formula(f)
    # many trajectories at once, of different lengths, as the end-to-end verdicts take them
    rng = np.random.default_rng(7)
    for seed in range(40):
        f, dim, Z, _ = case(seed)
        g = compile_formula(f, dim)
        runs = [Z, *(Z[: int(rng.integers(1, len(Z) + 1))] for _ in range(4)), Z[::-1], Z[:1]]
        want = [any(step_by_step(g, z)[v].any() for v in g.finals) for z in runs]
        assert satisfies_all(g, runs).tolist() == want, format_formula(f)
        assert [g.satisfies(z) for z in runs] == want
    assert satisfies_all(g, []).shape == (0,)


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=0, max_value=2**31))
def test_generated_witnesses_satisfy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dim = 2 + seed % 2
    f = random_formula(rng, random_atoms(rng, dim))
    try:
        Z = np.array(witness(choose_branches(f, rng), rng, dim, [], []))
    except NoWitness:
        return
    assert satisfies(f, Z)
    assert robustness(f, Z) > 0  # states are sampled in open interiors


def test_initial_region_constrains_first_state() -> None:
    a = Atom("a", Region.box([0, 0], [1, 1]))
    init = Region.box([5, 5], [6, 6])
    g = compile_formula(Achieve(a), 2, init, source_name="start")
    assert g.source == "start" and g.vertices["start"] == init
    assert g.satisfies(np.array([[5.5, 5.5], [0.5, 0.5]]))
    assert not g.satisfies(np.array([[3, 3], [0.5, 0.5]]))


def test_reading_edge_cases() -> None:
    a = Atom("a", Region.box([0, 0], [1, 1]))
    b = Atom("b", Region.box([0.5, 0.5], [2, 2]))
    s = Atom("s", Region.box([-1, -1], [1.5, 1.5]))
    # non-strict sequencing: one state in a ∩ b completes a; b
    one = np.array([[0.7, 0.7]])
    assert satisfies(Seq(Achieve(a), Achieve(b)), one)
    # ensuring binds up to completion only; states afterwards are free
    out = np.array([[0.2, 0.2], [5.0, 5.0]])
    assert satisfies(Ensuring(Achieve(a), s), out)
    # the hand-over state lies in both tasks' ensuring sets: so "achieve a; achieve b avoid a"
    # cannot hold (the state completing `achieve a` is in a), in the formula and in the graph
    f = Seq(Achieve(a), Ensuring(Achieve(b), Not(a)))
    for Z in (
        one,
        out,
        np.array([[0.2, 0.2], [1.8, 1.8]]),
        np.array([[3, 3], [0.2, 0.2], [1.8, 1.8]]),
    ):
        assert not satisfies(f, Z)
        assert not compile_formula(f, 2).satisfies(Z)


# ----------------------------------------------------------------------------- parser
REGIONS = {k: Region.box([i, i], [i + 1, i + 1]) for i, k in enumerate("abcdefgs")}


def P(text: str) -> Formula:
    return parse_formula(text, REGIONS)


def test_precedence() -> None:
    A = {k: Achieve(Atom(k, r)) for k, r in REGIONS.items()}
    assert P("achieve a; achieve b or achieve c; achieve d") == Or(
        Seq(A["a"], A["b"]), Seq(A["c"], A["d"])
    )
    s = Atom("s", REGIONS["s"])
    assert P("achieve a; achieve b ensuring s") == Seq(A["a"], Ensuring(A["b"], s))
    assert P("(achieve a; reach b) avoid s") == Ensuring(Seq(A["a"], A["b"]), Not(s))
    assert P("achieve !(a | b) & c") == Achieve(
        Conj(
            Conj(Not(Atom("a", REGIONS["a"])), Not(Atom("b", REGIONS["b"]))),
            Atom("c", REGIONS["c"]),
        )
    )
    assert P("achieve not not a") == A["a"]


@settings(max_examples=150, deadline=None)
@given(st.integers(min_value=0, max_value=2**31))
def test_format_parse_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    atoms = [Atom(k, r) for k, r in REGIONS.items()]
    f = random_formula(rng, atoms, depth=4)
    text = format_formula(f)
    assert P(text) == f, text
    assert format_formula(P(text)) == text


ERR_SPEC = """name = "t"
dim = 2

formula = "FORMULA"
[regions.a]
box = { lo = [0, 0], hi = [1, 1] }
[regions.b]
box = { lo = [2, 2], hi = [3, 3] }
[regions.c]
box = { lo = [0, 2], hi = [1, 3] }
"""


@pytest.mark.parametrize(
    ("formula", "col", "needle"),
    [
        ("achieve a; ; achieve b", 12, "expected a formula"),
        ("achieve a; achieve zz", 20, "unknown region 'zz'"),
        ("achieve a achieve b", 11, "missing ';' or 'or'"),
        ("(achieve a; achieve b", 22, "')' to close"),
        ("achieve a &", 12, "expected a predicate"),
        ("achieve a ensuring b @ c", 22, "unexpected character '@'"),
        ("achieve a) ", 10, "unbalanced"),
    ],
)
def test_formula_errors_point_at_the_column(formula: str, col: int, needle: str) -> None:
    text = ERR_SPEC.replace("FORMULA", formula)
    with pytest.raises(SpecError) as err:
        loads_spec(text, "t.toml")
    msg = str(err.value)
    assert msg.startswith(f"t.toml:4:{12 + col - 1}:"), msg
    assert needle in msg, msg


BASE = (
    'name = "t"\ndim = 2\nformula = "achieve a"\n[regions.a]\nbox = { lo = [0, 0], hi = [1, 1] }\n'
)


@pytest.mark.parametrize(
    ("extra", "where", "needle"),
    [
        (
            "[regions.b]\nbox = { lo = [0, 0, 0], hi = [1, 1] }\n",
            "t.toml:6:10:",
            "expected 2 numbers",
        ),
        ("[regions.b]\nbox = { lo = [nan, 0], hi = [1, 1] }\n", "t.toml:6:10:", "is nan"),
        ("[regions.b]\nbox = { lo = [2, 0], hi = [1, 1] }\n", "t.toml:6:10:", "above hi"),
        (
            '[regions.b]\ndifference = { of = "a", minus = "q" }\n',
            "t.toml:6:10:",
            "unknown region 'q'",
        ),
        ('[regions.b]\ndifference = { of = "a", minus = "a" }\n', "t.toml:6:10:", "is empty"),
        (
            "[regions.b]\nbox = { lo = [0, 0], hi = [1, 1] }\n[regions.a]\nx = 1\n",
            "line 8",
            "twice",
        ),
        ("[regions.b]\nsphere = { r = 1 }\n", "t.toml:6:10:", "exactly one of box"),
        ('[regions.b]\nunion = ["b"]\n', "t.toml:6:10:", "cycle"),
        (
            "[regions.b]\npolytope = { A = [[1, 0], [-1, 0], [0, 1], [0, -1]], b = [0, 0, 1, 0], "
            "strict = [true, false, false, false] }\n",
            "t.toml:6:10:",
            "region 'b' has no interior, and its strict rows (<) may leave it empty; give it width",
        ),
        ("[regions.or]\nbox = { lo = [0, 0], hi = [1, 1] }\n", "t.toml:6:10:", "keyword"),
        (
            "[regions.b]\npolytope = { A = [[1, 0]], b = [1, 2] }\n",
            "t.toml:6:10:",
            "one entry per row",
        ),
    ],
)
def test_spec_errors(extra: str, where: str, needle: str) -> None:
    with pytest.raises(SpecError) as err:
        loads_spec(BASE + extra, "t.toml")
    msg = str(err.value)
    assert where in msg and needle in msg, msg


def test_spec_top_level_errors() -> None:
    with pytest.raises(SpecError, match=r"t.toml:2:1: 'dim' must be a positive integer"):
        loads_spec(BASE.replace("dim = 2", "dim = 0"), "t.toml")
    with pytest.raises(SpecError, match=r"t.toml:1:1: unknown key 'nmae'"):
        loads_spec(BASE.replace("name", "nmae", 1), "t.toml")
    with pytest.raises(
        SpecError, match=r"t.toml:3:1: in the formula: the target of 'achieve' is unbounded"
    ):
        loads_spec(BASE.replace("achieve a", "achieve !a"), "t.toml")
    with pytest.raises(SpecError, match="coords"):
        loads_spec('coords = ["x"]\n' + BASE, "t.toml")


SPEC = """name = "nine-rooms-reach"
env = "autospec/NineRoomsReach-v0"
dim = 2
coords = ["x", "y"]
formula = "achieve start; (achieve m1 or achieve m2) ensuring safe; achieve goal"
[regions.start]
box = { lo = [0, 0], hi = [2, 2] }
[regions.m1]
box = { lo = [0.1, 4], hi = ["7/3", 6] }
[regions.m2]
box = { lo = [4, 0], hi = [6, 2] }
[regions.safe]
box = { lo = [-1, -1], hi = [11, 11] }
[regions.goal]
union = [
  { box = { lo = [8, 8], hi = [10, 10] } },
  { polytope = { A = [[1, 0], [0, 1], [-1, 0], [0, -1]], b = [5, 5, 0, 0] } },
]
[regions.tri]
polytope = { A = [[1, 0], [0, 1], [-1, -1]], b = [5, 5, -2], strict = [false, false, true] }
[regions.inner]
difference = { of = "safe", minus = "tri" }
"""


def test_spec_round_trip(tmp_path: Path) -> None:
    spec = loads_spec(SPEC, "x.toml")
    assert spec.regions["m1"] == Region.box(["1/10", 4], ["7/3", 6])
    path = tmp_path / "s.toml"
    spec.save(path)
    again = load_spec(path)
    assert again == spec
    assert again.to_toml() == spec.to_toml()
    assert [p.name for p in tmp_path.iterdir()] == ["s.toml"]  # no temp file left
    g = spec.compile()
    assert set(g.vertices) == {"init", "start", "m1", "m2", "goal"}
    assert g.finals == {"goal"}


def test_predicate_format_round_trip() -> None:
    a, b, c = (Atom(k, REGIONS[k]) for k in "abc")
    for p in (Conj(a, Disj(b, c)), Disj(Conj(a, b), Not(c)), Conj(a, Conj(b, c))):
        assert parse_formula("achieve " + format_predicate(p), REGIONS) == Achieve(p)
