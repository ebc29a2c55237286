"""Refinement witnesses: derive a step's obligations from ``(G, G_r, h)`` and discharge them.

A witness ``h`` maps each vertex of ``G_r`` to a vertex of ``G`` or to ``None`` (a fresh waypoint).
If the obligations of docs/DESIGN.md §5 hold, every trajectory satisfying ``G_r`` satisfies ``G``
(``proofs/Refinement.v``, ``refine_sound``). The obligations are always re-derived here from the
graphs and the map (by the same small function the stand-alone checker uses); nothing takes a
list of obligations from the caller.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region
from verify import checker
from verify.certificates import certify_subset
from verify.z3backend import DEFAULT_TIMEOUT_MS, SubsetResult, decide_subset

Witness = Mapping[str, str | None]


@dataclass(frozen=True)
class Obligation:
    """``P ⊆ Q`` with ``P`` a region of ``G_r`` and ``Q`` the region of ``G`` it must refine."""

    key: str  # for people: "vertex v" or "edge x->y in a=>b" (never parsed back)
    kind: str  # "vertex" or "edge"
    item_r: str | EdgeKey  # the vertex or the edge (x, y) of G_r
    item: str | EdgeKey  # the vertex or the edge (a, b) of G it must refine
    P: Region
    Q: Region

    @property
    def ident(self) -> checker.Key:
        return (self.kind, self.item_r, self.item)

    def describe(self) -> str:
        return f"{self.key}: {checker.describe(self.ident)}"

    def to_json(self, proof: list[dict[str, Any]]) -> dict[str, Any]:
        """The certificate entry of the export: the obligation named by its items, and the proof."""
        if self.kind == "vertex":
            return {"vertex": self.item_r, "onto": self.item, "proof": proof}
        return {"edge": list(self.item_r), "onto": list(self.item), "proof": proof}


@dataclass(frozen=True)
class ObligationResult:
    obligation: Obligation
    result: SubsetResult
    proof: list[dict[str, Any]] | None
    seconds: float


@dataclass(frozen=True)
class StepReport:
    """The outcome of verifying one refinement step."""

    structural_errors: tuple[str, ...]
    results: tuple[ObligationResult, ...] = ()
    seconds: float = 0.0
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.structural_errors and all(
            r.result.holds and r.proof is not None for r in self.results
        )

    @property
    def failure(self) -> str | None:
        """The first failing obligation, named, with the witness point when there is one."""
        if self.structural_errors:
            return self.structural_errors[0]
        for r in self.results:
            if not r.result.holds:
                extra = ""
                if r.result.witness is not None:
                    pt = ", ".join(str(v) for v in r.result.witness)
                    extra = f"; the point ({pt}) is in the first region but not the second"
                return f"{r.obligation.describe()} fails ({r.result.verdict}{extra})"
            if r.proof is None:
                return f"{r.obligation.describe()} holds but no certificate could be built"
        return None

    def certificates(self) -> list[dict[str, Any]]:
        return [r.obligation.to_json(r.proof) for r in self.results if r.proof is not None]


def _structure(g: AbstractGraph) -> dict[str, Any]:
    return {"V": g.vertices, "E": g.edges, "source": g.source, "finals": g.finals}


def derive_obligations(
    G: AbstractGraph, G_r: AbstractGraph, h: Witness
) -> tuple[list[str], list[Obligation]]:
    """Structural violations and subset obligations of the step ``G ⇝ G_r`` under ``h``."""
    if G.dim != G_r.dim:
        return [f"G has dimension {G.dim} but G_r has dimension {G_r.dim}"], []
    try:
        errors, raw = checker.derive(_structure(G), _structure(G_r), dict(h))
    except checker.Malformed as exc:  # a cap on the number of obligations
        return [str(exc)], []
    out = []
    for kind, item_r, item in raw:
        if kind == "vertex":
            key = f"vertex {item_r}"
            P, Q = G_r.vertices[item_r], G.vertices[item]
        else:
            key = f"edge {item_r[0]}->{item_r[1]} in {item[0]}=>{item[1]}"
            P, Q = G_r.edges[item_r], G.edges[item]
        out.append(Obligation(key, kind, item_r, item, P, Q))
    return errors, out


def verify_step(
    G: AbstractGraph,
    G_r: AbstractGraph,
    h: Witness,
    timeout_ms: int = DEFAULT_TIMEOUT_MS,
    stop_at_first_failure: bool = True,
) -> StepReport:
    """Decide every obligation with z3 and build its certificate. ``ok`` only if all hold."""
    t0 = time.perf_counter()
    errors, obligations = derive_obligations(G, G_r, h)
    if errors:
        return StepReport(tuple(errors), (), time.perf_counter() - t0)
    results = []
    for ob in obligations:
        t1 = time.perf_counter()
        res = decide_subset(ob.P, ob.Q, timeout_ms)
        proof = certify_subset(ob.P, ob.Q).proof if res.holds else None
        results.append(ObligationResult(ob, res, proof, time.perf_counter() - t1))
        if stop_at_first_failure and (not res.holds or proof is None):
            break
    report = StepReport((), tuple(results), time.perf_counter() - t0)
    if report.ok:
        # the step is only as good as what the exact checker accepts: run it now, not at export
        problem = _recheck(G, G_r, h, report)
        if problem is not None:
            return StepReport(
                (f"the exact checker rejects the step: {problem}",),
                tuple(results),
                time.perf_counter() - t0,
            )
    return report


def _recheck(G: AbstractGraph, G_r: AbstractGraph, h: Witness, report: StepReport) -> str | None:
    from spectrl.regions import RowTable

    table = RowTable(G.dim)
    doc = {
        "format": checker.FORMAT,
        "version": checker.VERSION,
        "dim": G.dim,
        "graphs": [G.to_json(table), G_r.to_json(table)],
        "steps": [{"witness": dict(h), "certificates": report.certificates()}],
    }
    doc["rows"] = table.to_json()
    try:
        checker.check_export(doc)
    except (checker.Refuted, checker.Malformed) as exc:
        return str(exc)
    return None
