"""Refinement witnesses: obligations, soundness on generated trajectories, rejections, export."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectrl.errors import AutoSpecError, GraphError
from spectrl.graph import AbstractGraph
from spectrl.regions import Polytope, Region
from verify import checker
from verify.export import CertifiedChain
from verify.witness import derive_obligations, verify_step

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _box(rng: np.random.Generator, size: float) -> Region:
    lo = np.round(rng.uniform(0, 20 - size, 2), 1)
    return Region.box(list(lo), list(lo + size))


def random_graph(rng: np.random.Generator) -> AbstractGraph:
    n = int(rng.integers(3, 7))
    names = ["s", *[f"v{i}" for i in range(1, n)]]
    V = {v: _box(rng, 6.0) for v in names}
    E = {}
    for i in range(n - 1):
        E[(names[i], names[i + 1])] = Region.box([-1, -1], [21, 21]).difference(_box(rng, 2.0))
        for j in range(i + 2, n):
            if rng.random() < 0.3:
                E[(names[i], names[j])] = Region.box([-1, -1], [21, 21])
    return AbstractGraph(2, V, E, "s", {names[-1]})


def random_path(g: AbstractGraph, rng: np.random.Generator) -> list[str] | None:
    path = [g.source]
    while path[-1] not in g.finals or (g.successors(path[-1]) and rng.random() < 0.2):
        succ = g.successors(path[-1])
        if not succ:
            return None if path[-1] not in g.finals else path
        path.append(str(rng.choice(list(succ))))
    return path


def trajectory_for(g: AbstractGraph, rng: np.random.Generator) -> np.ndarray | None:
    """A trajectory that satisfies ``g`` by construction: walk a path, one state in each vertex
    region (inside the next edge's safe set), safe states in between."""
    path = random_path(g, rng)
    if path is None:
        return None
    states: list[np.ndarray] = []
    for j, u in enumerate(path):
        here = g.vertices[u]
        if j + 1 < len(path):
            here = here.intersect(g.edges[(u, path[j + 1])])
        try:
            states.append(here.sample(1, rng)[0])
        except AutoSpecError:
            return None
        if j + 1 < len(path):
            safe = g.edges[(u, path[j + 1])]
            states.extend(safe.sample(int(rng.integers(0, 3)), rng))
    Z = np.array(states)
    assert g.satisfies(Z), "generator bug: the walk must satisfy the graph it walked"
    return Z


def refine(g: AbstractGraph, shape: str, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """One refinement step of the given shape on a random edge, with its witness."""
    edges = list(g.edges)
    u, v = edges[int(rng.integers(len(edges)))]
    V, E = dict(g.vertices), dict(g.edges)
    ident: dict[str, str | None] = {x: x for x in V}
    if shape == "seq":  # ReachRefine + AvoidRefine
        V[v] = V[v].intersect(_box(rng, 4.0))
        E[(u, v)] = E[(u, v)].difference(_box(rng, 3.0))
        return g.replace(vertices=V, edges=E), ident
    if shape == "add":
        w = g.fresh_name("w")
        V[w] = E[(u, v)].intersect(_box(rng, 8.0))
        E[(u, w)] = E[(u, v)]
        E[(w, v)] = E[(u, v)]
        del E[(u, v)]
        return g.replace(vertices=V, edges=E), {**ident, w: None}
    if shape == "past":
        us = g.fresh_name(f"{u}*")
        V[us] = V[u].cut([1, -1], float(rng.integers(-5, 5)))
        for p in g.predecessors(u):
            E[(p, us)] = E[(p, u)]
        E[(us, v)] = E[(u, v)]
        del E[(u, v)]
        src = us if u == g.source and rng.random() < 0.5 else g.source
        finals = set(g.finals) | ({us} if u in g.finals else set())
        if src == us:
            V[u] = V[u]  # u stays; the refined source is u*
        return g.replace(vertices=V, edges=E, source=src, finals=finals), {**ident, us: u}
    if shape == "or":
        parents = [p for p in g.predecessors(v) if p != u]
        if not parents:
            return None
        ui = parents[int(rng.integers(len(parents)))]
        c = g.fresh_name(f"{ui}_copy")
        V[c] = V[ui]
        E[(u, c)] = E[(u, v)]
        E[(c, v)] = E[(u, v)].intersect(E[(ui, v)])
        if rng.random() < 0.5:
            del E[(u, v)]
        return g.replace(vertices=V, edges=E), {**ident, c: None}
    raise AssertionError(shape)


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.sampled_from(["seq", "add", "past", "or"]))
def test_refinement_steps_are_sound(seed: int, shape: str) -> None:
    rng = np.random.default_rng(seed)
    g = random_graph(rng)
    step = refine(g, shape, rng)
    if step is None:
        return
    g_r, h = step
    report = verify_step(g, g_r, h)
    assert report.ok, report.failure
    hits = 0
    for _ in range(10):
        Z = trajectory_for(g_r, rng)
        if Z is None:
            continue
        hits += 1
        assert g.satisfies(Z), f"{shape}: a trajectory satisfying G_r violates G"
    chain = CertifiedChain(g)
    chain.add(g_r, h, report, {"procedure": shape})
    doc = json.loads(json.dumps(chain.to_json()))
    assert checker.check_export(doc) == len(report.results)


def test_generated_trajectories_exercise_the_implication() -> None:
    rng = np.random.default_rng(7)
    made = sum(trajectory_for(random_graph(rng), rng) is not None for _ in range(40))
    assert made >= 20


def _base() -> AbstractGraph:
    V = {
        "s": Region.box([0, 0], [2, 2]),
        "m": Region.box([4, 4], [6, 6]),
        "g": Region.box([8, 8], [10, 10]),
    }
    E = {("s", "m"): Region.universe(2), ("m", "g"): Region.box([-1, -1], [11, 11])}
    return AbstractGraph(2, V, E, "s", {"g"})


def test_vertex_region_not_a_subset_is_named() -> None:
    g = _base()
    V = dict(g.vertices)
    V["m"] = Region.box([4, 4], [7, 6])
    rep = verify_step(g, g.replace(vertices=V), {v: v for v in V})
    assert not rep.ok and rep.failure is not None
    assert "vertex m" in rep.failure and "is in the first region but not the second" in rep.failure


def test_macro_edge_onto_a_non_edge_is_rejected() -> None:
    g = _base()
    E = dict(g.edges)
    E[("s", "g")] = Region.universe(2)
    rep = verify_step(g, g.replace(edges=E), {v: v for v in g.vertices})
    assert not rep.ok and rep.failure is not None and "s -> g" in rep.failure


def test_cycle_is_rejected() -> None:
    g = _base()
    V = dict(g.vertices)
    V["w"] = Region.box([4, 4], [5, 5])
    E = dict(g.edges)
    E[("m", "w")] = Region.universe(2)
    E[("w", "m")] = Region.universe(2)
    with pytest.raises(GraphError, match="cycle"):  # legal to build, not to monitor
        g.replace(vertices=V, edges=E).satisfies(np.zeros((1, 2)))
    rep = verify_step(g, g.replace(vertices=V, edges=E), {**{v: v for v in g.vertices}, "w": None})
    assert not rep.ok and rep.failure is not None and "cycle" in rep.failure


def test_unmapped_final_and_wrong_source_are_rejected() -> None:
    g = _base()
    rep = verify_step(g, g, {"s": "s", "m": "m", "g": None})
    assert not rep.ok and rep.failure is not None and "final vertex 'g'" in rep.failure
    rep = verify_step(g, g, {"s": "m", "m": "m", "g": "g"})
    assert not rep.ok and rep.failure is not None and "source" in rep.failure
    rep = verify_step(g, g, {"s": "s", "m": "m"})
    assert not rep.ok and rep.failure is not None and "exactly the vertices" in rep.failure


def test_waypoint_obligations_cover_every_edge_of_the_detour() -> None:
    g = _base()
    V = dict(g.vertices)
    V["w"] = Region.box([6, 6], [7, 7])
    E = dict(g.edges)
    E[("m", "w")] = Region.box([-1, -1], [11, 11])
    E[("w", "g")] = Region.box([-1, -1], [12, 11])  # too large: must be caught
    del E[("m", "g")]
    errors, obs = derive_obligations(
        g, g.replace(vertices=V, edges=E), {**{v: v for v in g.vertices}, "w": None}
    )
    assert not errors
    keys = {o.key for o in obs}
    assert "edge m->w in m=>g" in keys and "edge w->g in m=>g" in keys
    rep = verify_step(g, g.replace(vertices=V, edges=E), {**{v: v for v in g.vertices}, "w": None})
    assert not rep.ok and rep.failure is not None and "w->g" in rep.failure


def test_export_rejects_any_tampering(tmp_path: Path) -> None:
    g = _base()
    V = dict(g.vertices)
    V["g"] = V["g"].intersect(Polytope.box([8.5, 8.5], [10, 10]))
    g_r = g.replace(vertices=V)
    h = {v: v for v in V}
    rep = verify_step(g, g_r, h)
    assert rep.ok
    chain = CertifiedChain(g)
    chain.add(g_r, h, rep)
    path = chain.write(tmp_path / "export.json")
    assert checker.main([str(path)]) == 0
    doc = json.loads(path.read_text())
    bad = copy.deepcopy(doc)
    bad["steps"][0]["witness"]["g"] = "m"
    assert _verdict(bad) == "refuted"
    bad = copy.deepcopy(doc)
    certs = bad["steps"][0]["certificates"]
    certs.remove(next(c for c in certs if c.get("vertex") == "g"))
    assert _verdict(bad) == "refuted"
    bad = copy.deepcopy(doc)
    bad["graphs"][1]["vertices"]["g"] = bad["graphs"][0]["vertices"]["m"]
    assert _verdict(bad) == "refuted"
    bad = copy.deepcopy(doc)
    bad["graphs"][1]["source"] = "nope"
    assert _verdict(bad) == "malformed"


def _verdict(doc: object) -> str:
    try:
        checker.check_export(doc)
    except checker.Refuted:
        return "refuted"
    except checker.Malformed:
        return "malformed"
    return "certified"


def test_a_wrong_certificate_is_caught_before_the_step_is_accepted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import verify.witness as witness
    from verify.certificates import CertifyResult

    g = _base()
    V = dict(g.vertices)
    V["g"] = V["g"].intersect(Polytope.box([8.5, 8.5], [10, 10]))
    bogus = [{"cover": 0, "rows": [{"lambda": [[0, "2"]]}] * 4}]
    monkeypatch.setattr(witness, "certify_subset", lambda P, Q: CertifyResult(bogus))
    rep = verify_step(g, g.replace(vertices=V), {v: v for v in V})
    assert not rep.ok and rep.failure is not None and "exact checker rejects" in rep.failure


def test_vertex_names_with_arrows_are_names() -> None:
    """Obligations are keyed by tuples: a name such as 'a->b' is never split (issue #14)."""
    g = _base()
    V = {("s->m" if v == "m" else v): r for v, r in g.vertices.items()}
    E = {tuple("s->m" if x == "m" else x for x in e): r for e, r in g.edges.items()}
    g = AbstractGraph(2, V, E, "s", {"g"})
    V2 = dict(V)
    V2["w->g"] = Region.box([6, 6], [7, 7])
    E2 = dict(E)
    E2[("s->m", "w->g")] = E[("s->m", "g")]
    E2[("w->g", "g")] = E[("s->m", "g")]
    del E2[("s->m", "g")]
    h = {**{v: v for v in V}, "w->g": None}
    rep = verify_step(g, g.replace(vertices=V2, edges=E2), h)
    assert rep.ok, rep.failure
    chain = CertifiedChain(g)
    chain.add(g.replace(vertices=V2, edges=E2), h, rep)
    assert checker.check_export(json.loads(json.dumps(chain.to_json()))) == len(rep.results)
