"""Algorithm 1 of the paper, where nothing unproven is ever trained or accepted.

For each edge whose learned policy is below the threshold ``p``, the procedures' candidates are
tried in order (SeqRefine, AddRefine, PastRefine, OrRefine). Each candidate is first verified —
every obligation of DESIGN.md §5 discharged by z3 and certified — and only then trained (new and
changed edges only; every other policy is reused and re-evaluated from its new start states).
The first candidate whose route reaches ``p`` is accepted; if none does, the best verified
candidate that improves the edge is accepted and the log says so.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from refine.learn import EdgeEnvFactory, LearnConfig, LearnResult
from refine.learn import learn as run_learner
from refine.procedures import Candidate, CannotRefine, Params, candidates
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from verify.export import CertifiedChain
from verify.witness import StepReport, verify_step

Log = Callable[[str], None]


@dataclass(frozen=True)
class RefineConfig:
    threshold: float = 0.99
    learner: str = "dirl"
    params: Params = field(default_factory=Params)
    max_refinements: int = 10
    verify_timeout_ms: int = 20_000
    keep_best: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise AutoSpecError(f"the threshold p must be in (0, 1], got {self.threshold}")
        if self.max_refinements < 0:
            raise AutoSpecError(f"max_refinements must be >= 0, got {self.max_refinements}")


@dataclass
class Attempt:
    """One candidate tried on one weak edge (a row of the refinement log and summary.json)."""

    step: int
    edge: EdgeKey
    procedure: str
    description: str
    verified: bool
    accepted: bool = False
    failure: str | None = None
    obligations: int = 0
    verify_seconds: float = 0.0
    p_before: float = 0.0
    p_after: float | None = None
    route: tuple[EdgeKey, ...] = ()
    timesteps: int = 0
    seconds: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "edge": list(self.edge),
            "procedure": self.procedure,
            "description": self.description,
            "verified": self.verified,
            "accepted": self.accepted,
            "failure": self.failure,
            "obligations": self.obligations,
            "verify_seconds": round(self.verify_seconds, 4),
            "success_before": self.p_before,
            "success_after": self.p_after,
            "route": [list(e) for e in self.route],
            "timesteps": self.timesteps,
            "seconds": round(self.seconds, 2),
            "details": self.details,
        }


@dataclass
class Outcome:
    initial: LearnResult
    final: LearnResult
    chain: CertifiedChain
    attempts: list[Attempt]


def learn(
    name: str,
    graph: AbstractGraph,
    factory: EdgeEnvFactory,
    config: LearnConfig,
    reuse: dict[EdgeKey, Any] | None = None,
    on_edge: Callable[[EdgeKey, Any], None] | None = None,
) -> LearnResult:
    return run_learner(graph, factory, name, config, reuse=reuse, on_edge=on_edge)


def route_success(
    result: LearnResult, route: tuple[EdgeKey, ...], old: AbstractGraph | None = None
) -> float:
    """Product of the route's edge estimates. A route that starts at a vertex the refinement
    created (PastRefine's ``u*``) must first be entered: its best incoming edge counts too."""
    p = 1.0
    for e in route:
        ro = result.rollouts.get(e)
        p *= 0.0 if ro is None else ro.p_hat
    if route and old is not None and route[0][0] not in old.vertices:
        first = route[0][0]
        into = [ro.p_hat for (a, b), ro in result.rollouts.items() if b == first]
        p *= max(into, default=0.0)
    return p


def baseline(result: LearnResult, old: AbstractGraph, cand: Candidate) -> float:
    """What the candidate's route must beat: the weak edge's estimate, times the best way into
    its source when the route starts at a vertex the refinement created (so both sides count
    the same edges)."""
    p = result.rollouts[cand.edge].p_hat
    first = cand.route[0][0] if cand.route else None
    if first is not None and first not in old.vertices:
        u = cand.witness.get(first)
        if u is not None and u != old.source:
            p *= max((ro.p_hat for (a, b), ro in result.rollouts.items() if b == u), default=0.0)
    return p


def weak_edges(result: LearnResult, threshold: float, done: set[EdgeKey]) -> list[EdgeKey]:
    """Learned edges below ``p``: those on the best path first (in path order), then the rest,
    weakest first (when no path works, the blocking edge is the one to repair)."""
    weak = [e for e, ro in result.rollouts.items() if ro.p_hat < threshold and e not in done]
    path = result.best_path or ()
    on_path = [(path[i], path[i + 1]) for i in range(len(path) - 1)]
    first = [e for e in on_path if e in weak]
    rest = sorted((e for e in weak if e not in first), key=lambda e: result.rollouts[e].p_hat)
    return first + rest


def reusable(
    result: LearnResult, old: AbstractGraph, new: AbstractGraph, train: tuple[EdgeKey, ...]
) -> dict[EdgeKey, Any]:
    """Policies whose edge task is unchanged (same safe set, same target region)."""
    out = {}
    for e, pol in result.policies.items():
        if e in train or e not in new.edges:
            continue
        if new.edges[e] == old.edges[e] and new.vertices[e[1]] == old.vertices[e[1]]:
            out[e] = pol
    return out


def autospec(
    graph: AbstractGraph,
    factory: EdgeEnvFactory,
    learn_config: LearnConfig,
    config: RefineConfig,
    log: Log = print,
    on_accept: Callable[[CertifiedChain, LearnResult, list[Attempt]], None] | None = None,
    on_attempt: Callable[[list[Attempt]], None] | None = None,
    initial: LearnResult | None = None,
    chain: CertifiedChain | None = None,
    done: set[EdgeKey] | None = None,
) -> Outcome:
    """Run the verified refinement loop from ``graph`` (or resume from ``chain``/``initial``)."""
    chain = chain or CertifiedChain(graph)
    g = chain.current
    if initial is None:
        log(f"learning the coarse specification with {config.learner} ...")
        initial = learn(config.learner, g, factory, learn_config)
    result = initial
    _report(log, "initial", result)
    attempts: list[Attempt] = []
    done = set() if done is None else done
    while len(chain.steps) < config.max_refinements:
        weak = weak_edges(result, config.threshold, done)
        if not weak:
            log(
                f"every learned edge reaches p = {config.threshold}"
                if not done
                else "no weak edge left to refine"
            )
            break
        e = weak[0]
        done.add(e)
        p_e = result.rollouts[e].p_hat
        log(f"weak edge {e[0]} -> {e[1]}: P = {p_e:.3f} < p = {config.threshold}")
        accepted = _refine_edge(
            g,
            e,
            result,
            factory,
            learn_config,
            config,
            log,
            attempts,
            len(chain.steps) + 1,
            on_attempt,
        )
        if accepted is None:
            continue
        cand, report, res_c, att = accepted
        chain.add(
            cand.graph,
            cand.witness,
            report,
            {
                "procedure": cand.procedure,
                "edge": list(e),
                "description": cand.description,
                "success_before": att.p_before,
                "success_after": att.p_after,
            },
        )
        g, result = cand.graph, res_c
        _report(log, f"after step {len(chain.steps)}", result)
        if on_accept is not None:
            on_accept(chain, result, attempts)
    return Outcome(initial, result, chain, attempts)


def _refine_edge(
    g: AbstractGraph,
    e: EdgeKey,
    result: LearnResult,
    factory: EdgeEnvFactory,
    learn_config: LearnConfig,
    config: RefineConfig,
    log: Log,
    attempts: list[Attempt],
    step: int,
    on_attempt: Callable[[list[Attempt]], None] | None,
) -> tuple[Candidate, StepReport, LearnResult, Attempt] | None:
    best: tuple[Candidate, StepReport, LearnResult, Attempt] | None = None
    for out in candidates(g, e, result.rollouts[e], config.params):
        if isinstance(out, CannotRefine):
            log(f"  {out.procedure}: cannot refine ({out.reason})")
            continue
        t0 = time.perf_counter()
        before = baseline(result, g, out)
        report = verify_step(g, out.graph, out.witness, config.verify_timeout_ms)
        att = Attempt(
            step,
            e,
            out.procedure,
            out.description,
            report.ok,
            failure=report.failure,
            obligations=len(report.results),
            verify_seconds=report.seconds,
            p_before=before,
            route=out.route,
            details=out.details,
        )
        attempts.append(att)
        if not report.ok:
            log(f"  {out.procedure}: REJECTED by verification: {report.failure}")
            if on_attempt:
                on_attempt(attempts)
            continue
        log(
            f"  {out.procedure}: verified ({len(report.results)} obligations, "
            f"{report.seconds:.2f} s); training {', '.join(f'{a}->{b}' for a, b in out.train)}"
        )
        res_c = learn(
            config.learner,
            out.graph,
            factory,
            learn_config,
            reuse=reusable(result, g, out.graph, out.train),
        )
        att.p_after = route_success(res_c, out.route, g)
        att.timesteps = res_c.total_timesteps
        att.seconds = time.perf_counter() - t0
        log(
            f"  {out.procedure}: route success {att.p_after:.3f} (was {before:.3f}), "
            f"end-to-end {res_c.end_to_end_p:.3f}"
        )
        if on_attempt:
            on_attempt(attempts)
        if att.p_after >= config.threshold:
            att.accepted = True
            log(f"  accepted {out.procedure}: {out.description}")
            return out, report, res_c, att
        if att.p_after > before and (best is None or att.p_after > (best[3].p_after or 0.0)):
            best = (out, report, res_c, att)
    if best is not None and config.keep_best:
        best[3].accepted = True
        log(
            f"  no candidate reached p = {config.threshold}; accepted the best verified one "
            f"that improves the edge: {best[0].procedure} ({best[3].p_after:.3f} > "
            f"{best[3].p_before:.3f})"
        )
        return best
    log(f"  no verified candidate improved {e[0]} -> {e[1]}")
    return None


def _report(log: Log, when: str, r: LearnResult) -> None:
    lo, hi = r.end_to_end_ci
    plo, phi = r.product_ci
    path = " -> ".join(r.best_path) if r.best_path else "none"
    log(
        f"[{when}] best path {path}; product of edge estimates {r.product:.3f} "
        f"[{plo:.3f}, {phi:.3f}]; end-to-end success {r.end_to_end_p:.3f} [{lo:.3f}, {hi:.3f}]"
    )
