"""Algorithm 1 of the paper, where nothing unproven is ever trained or accepted.

For each edge whose learned policy is below the threshold ``p``, the procedures' candidates are
tried in order (SeqRefine, AddRefine, PastRefine, OrRefine). Each candidate is first verified
(every obligation of docs/DESIGN.md §5 discharged by z3 and certified) and only then trained
(new and changed edges only; every other policy is reused and re-evaluated from its new start
states).
The first candidate whose route reaches ``p`` is accepted; if none does, RouteRefine's
candidate (waypoints on an explored route, where the environment can start runs at given
states) is tried too, and the best verified candidate that improves the edge is accepted and
the log says so. With ``route_first`` (off by default), an edge far below ``p`` is given
RouteRefine's candidate before the procedures, and keeps it if its route reaches that bar.

A :class:`RefinementRun` holds the whole state of a run (the certified chain, the current
learning result, every attempt, the edges tried and their estimates then: an edge is tried
again once a step elsewhere has changed its estimate); :class:`RunHooks` are told of every
attempt and accepted step (a run directory checkpoints there).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from envs.edge import EdgeEnvFactory
from refine.attempts import AcceptedStep, Attempt, Trial
from refine.horizons import candidate_horizons, chain_horizons
from refine.learn import LearnResult, edge_seed
from refine.learn.measure import measured
from refine.learn.plan import candidate_switch, chain_switches
from refine.loopconfig import RefineConfig
from refine.parallel import Executor, JobFailed, SerialExecutor
from refine.probe import probed_past_refine
from refine.procedures import Candidate, CannotRefine, Outcome, candidates
from refine.protocols import LearnerLike
from refine.routing import explore_refine
from refine.scoring import (
    baseline,
    lowers,
    no_op,
    report,
    reusable,
    route_success,
    stop_reason,
    versus,
    weak_edges,
)
from spectrl.graph import AbstractGraph, EdgeKey
from verify.export import CertifiedChain
from verify.witness import StepReport, verify_step

Log = Callable[[str], None]
_LOG = logging.getLogger(__name__)


class RunHooks:
    """Told of every attempt and every accepted step (override what you need)."""

    def on_attempt(self, run: RefinementRun, attempt: Attempt) -> None:
        return None

    def on_accept(self, run: RefinementRun, step: AcceptedStep) -> None:
        return None


class RefinementRun:
    """The state of one refinement run: the certified chain, the current learning result, every
    attempt and the edges tried. :meth:`run` refines until no weak edge is left,
    ``max_refinements`` steps are accepted or the end-to-end success reaches ``until``;
    ``stop_reason`` says which."""

    def __init__(
        self,
        factory: EdgeEnvFactory,
        learner: LearnerLike,
        config: RefineConfig,
        chain: CertifiedChain,
        initial: LearnResult,
        *,
        hooks: RunHooks | None = None,
        log: Log = _LOG.info,
        tried: Mapping[EdgeKey, float | None] | None = None,
        resumed: bool = False,
        executor: Executor | None = None,
        retried: int = 0,
    ) -> None:
        self.factory = factory
        self.learner = learner
        self.config = config
        self.chain = chain
        self.initial = initial
        self.result = initial
        self.hooks = hooks or RunHooks()
        self.log = log
        #: the weak edges tried, with their estimate then (None: unknown, an old checkpoint)
        self.tried: dict[EdgeKey, float | None] = dict(tried or {})
        #: the retry rounds begun (``RefineConfig.retries``), kept in the checkpoint's state
        self.retried = retried
        self.attempts: list[Attempt] = []
        self.steps: list[AcceptedStep] = []
        self.stop_reason = ""
        #: the run continues an interrupted one (its first report is a re-evaluation)
        self.resumed = resumed
        #: trains up to ``workers`` candidates of a weak edge at once (None: in this process)
        self.executor = executor

    @property
    def graph(self) -> AbstractGraph:
        return self.chain.current

    def run(self) -> RefinementRun:
        first = "resumed" if self.resumed or self.chain.steps else "initial"
        report(self.log, first, self.result)
        while True:
            if reached := self._reached():
                self.stop_reason = reached
                break
            if len(self.chain.steps) >= self.config.max_refinements:
                self.stop_reason = f"reached --max-refinements = {self.config.max_refinements}"
                break
            weak = weak_edges(self.result, self.config.threshold, self.tried, self._paper)
            if not weak and self._retry():
                weak = weak_edges(self.result, self.config.threshold, self.tried, self._paper)
            if not weak:
                p = self.config.threshold
                self.stop_reason = stop_reason(self.result, p, self.tried)
                if self.retried:
                    self.stop_reason += f" (after {self.retried} retry round(s))"
                break
            self.refine(weak[0])
        self.log(self.stop_reason)
        return self

    def _reached(self) -> str:
        """Why the run stops at ``until`` ('' if it does not): the measured end-to-end
        success, not the product of edge estimates, is the bar."""
        until, r = self.config.until, self.result
        if not until or not r.best_path or r.end_to_end_p < until:
            return ""
        return f"end-to-end success {r.end_to_end_p:.3f} reached --until {until}"

    def _retry(self) -> bool:
        """Begin a retry round if one is left and an edge of the best plan is below ``p``:
        those edges are tried again (the ones that hold the measured success down), and the
        labels of their candidates' learn calls (their training seeds) are new, since they
        count the attempts made at this step."""
        plan, p = self.result.plan, self.config.threshold
        on = [e for e in (plan.edges if plan is not None else []) if e in self.result.rollouts]
        below = [e for e in on if self.result.rollouts[e].p_hat < p]
        if self.retried >= self.config.retries or not below:
            return False
        self.retried += 1
        self.log(
            f"every weak edge was tried at its current estimate; retry round {self.retried} of "
            f"{self.config.retries}: the {len(below)} below p on the best path are tried again, "
            "their candidates trained from new seeds"
        )
        for e in below:
            self.tried.pop(e, None)
        return True

    def _paper(self, e: EdgeKey) -> bool:
        """Whether one of the paper's procedures has a candidate for ``e`` (before training)."""
        g, ro = self.graph, self.result.rollouts[e]
        outs = candidates(g, e, ro, self.config.params)
        return any(isinstance(no_op(g, o), Candidate) for o in outs)

    def refine(self, e: EdgeKey) -> AcceptedStep | None:
        """Try the procedures on the weak edge ``e``; accept the chosen candidate, if any."""
        p_e = self.result.rollouts[e].p_hat
        self.tried[e] = p_e
        self.log(f"weak edge {e[0]} -> {e[1]}: P = {p_e:.3f} < p = {self.config.threshold}")
        trial = self._choose(e)
        if trial is None:
            return None
        cand = trial.candidate
        step = AcceptedStep(
            len(self.chain.steps) + 1,
            e,
            cand.procedure,
            cand.description,
            trial.attempt.p_before,
            trial.p_after,
        )
        info = step.info()
        for key in ("switch", "horizons"):  # the path policy needs them wherever it goes
            if key in cand.details:
                info[key] = cand.details[key]
        done = self._complete(trial)
        if (why := lowers(self.result, done)) is not None:
            trial.attempt.accepted = False
            trial.attempt.failure = f"refused once its whole graph was learned: {why}"
            self.log(f"  {cand.procedure}: {trial.attempt.failure}")
            self.hooks.on_attempt(self, trial.attempt)
            return None
        self.chain.add(cand.graph, cand.witness, trial.report, info)
        self.result = done
        self.steps.append(step)
        report(self.log, f"after step {step.index}", self.result)
        self.hooks.on_accept(self, step)
        return step

    def _complete(self, trial: Trial) -> LearnResult:
        """The chosen candidate's result on its whole graph, with its end-to-end runs."""
        done = trial.result
        if getattr(done, "deferred", None):  # the edges past its route, estimated now
            kw = self._kw(trial.candidate, trial.label, done)
            done = done.completed_by(self.learner.learn(trial.candidate.graph, self.factory, **kw))
            trial.attempt.timesteps = done.total_timesteps  # what the whole call would train
        if isinstance(done, LearnResult):  # its end-to-end runs, left out in training
            done = measured(done, self.factory)
        return done

    def _choose(self, e: EdgeKey) -> Trial | None:
        """The first verified candidate reaching ``p``, else the best one that improves ``e``
        (an edge below ``route_first``: RouteRefine's first, taken if it reaches that)."""
        best: Trial | None = None
        g, result, c = self.graph, self.result, self.config
        # an edge far below p: a route first, which the procedures' cuts rarely beat there
        early = c.explore is not None and result.rollouts[e].p_hat < c.route_first
        found = self._explore(e, None) if early else None
        if (
            found is not None
            and found.p_after >= c.route_first
            and (c.keep_best or found.p_after >= c.threshold)
        ):
            found.attempt.accepted = True
            self.log(f"  accepted route_refine, tried first: {found.candidate.description}")
            return found
        outs = [no_op(g, o) for o in candidates(g, e, result.rollouts[e], self.config.params)]
        route = None if early else self._route_ahead(e, outs)
        for trial in self._trials(outs, route):
            if trial.p_after >= self.config.threshold:
                trial.attempt.accepted = True
                self.log(f"  accepted {trial.candidate.procedure}: {trial.candidate.description}")
                return trial
            if trial.p_after > trial.attempt.p_before and (
                best is None or trial.p_after > best.p_after
            ):
                best = trial
        if self.config.explore is not None:
            # an edge the procedures leave short of p: a multi-room edge at 0.6 is one that
            # waypoints in sight of each other can carry further than any one cut of its target
            found = found if early else self._explore(e, route)
            if found is None and best is None and not any(self.result.rollouts[e].success):
                found = self._probe(e)  # its runs start where β(v) cannot be reached from
            if found is not None and (best is None or found.p_after > best.p_after):
                best = found
        if best is not None and best.p_after >= self.config.threshold:
            best.attempt.accepted = True
            self.log(f"  accepted {best.candidate.procedure}: {best.candidate.description}")
            return best
        if best is not None and self.config.keep_best:
            best.attempt.accepted = True
            now, then = versus(best.p_after, best.attempt.p_before)
            self.log(
                f"  no candidate reached p = {self.config.threshold}; accepted the best verified "
                f"one that improves the edge: {best.candidate.procedure} ({now} > {then})"
            )
            return best
        self.log(f"  no verified candidate improved {e[0]} -> {e[1]}")
        return None

    def _explore(self, e: EdgeKey, route: _Pending | CannotRefine | None) -> Trial | None:
        """RouteRefine: where no candidate brought ``e`` to ``p``, waypoints along an explored
        route (``route``: its candidate, already made and perhaps trained, see
        :meth:`_route_ahead`); None unless it improves the edge."""
        trial = (
            self._settle(route) if route is not None else next(self._trials([self._route(e)]), None)
        )
        return trial if trial is not None and trial.p_after > trial.attempt.p_before else None

    def _probe(self, e: EdgeKey) -> Trial | None:
        """PastRefine on the starts exploration reached β(v) from (:mod:`refine.probe`)."""
        c, seed = self.config, edge_seed(self.config.seed, e, f"probe{len(self.chain.steps)}")
        assert c.explore is not None
        ro = self.result.rollouts[e]
        out = probed_past_refine(self.graph, e, ro, self.factory, c.explore, seed, c.params)
        trial = next(self._trials([no_op(self.graph, out)]), None)
        return trial if trial is not None and trial.p_after > trial.attempt.p_before else None

    def _route(self, e: EdgeKey) -> Outcome:
        assert self.config.explore is not None
        ro = self.result.rollouts[e]
        seed = edge_seed(self.config.seed, e, f"explore{len(self.chain.steps)}")
        # the route that is missing starts where the runs fail
        runs = [t for t, ok in zip(ro.trajectories, ro.success, strict=True) if not ok]
        return explore_refine(
            self.graph,
            e,
            runs or list(ro.trajectories),
            self.factory,
            self.config.explore,
            seed,
            starts=ro.starts,
        )

    def _route_ahead(self, e: EdgeKey, outs: list[Outcome]) -> _Pending | CannotRefine | None:
        """With workers, RouteRefine's candidate is made and verified now and trained with the
        first batch. The decision is the serial run's: it is used, and recorded, only if no
        other candidate reaches ``p``, which is when the serial run would make and train the
        same one."""
        if self.config.explore is None or self._ahead == 1:
            return None
        self.log(
            "  route_refine: made ahead, to train beside the other candidates (used only if "
            "none of them reaches p)"
        )
        out = self._route(e)
        if isinstance(out, CannotRefine):
            return out
        return self._verify(out, sum(isinstance(o, Candidate) for o in outs))

    def _trials(
        self, outs: Iterable[Outcome], extra: _Pending | CannotRefine | None = None
    ) -> Iterator[Trial]:
        """The verified candidates of ``outs`` trained, in order. Up to ``workers`` of them are
        verified ahead and trained together (``extra``, a candidate made ahead, is trained with
        the first batch but not recorded here); each is recorded (and the hooks told) only when
        its turn comes, so a consumer that stops at an accepted candidate leaves the attempts
        exactly as a serial run would, and the candidates trained past it are dropped."""
        queue: list[Outcome] = list(outs)
        first = True
        while queue or first:
            batch: list[_Pending | CannotRefine] = []
            while queue and sum(isinstance(b, _Pending) and b.rep.ok for b in batch) < self._ahead:
                out = queue.pop(0)
                batch.append(out if isinstance(out, CannotRefine) else self._verify(out, batch))
            todo = [b for b in batch if isinstance(b, _Pending) and b.rep.ok]
            if first and isinstance(extra, _Pending) and extra.rep.ok:
                todo.append(extra)
            first = False
            for p, res in zip(todo, self._train(todo), strict=True):
                p.result = res
            for item in batch:
                trial = self._settle(item)
                if trial is not None:
                    yield trial

    @property
    def _ahead(self) -> int:
        return 1 if self.executor is None else self.executor.workers

    def _verify(self, cand: Candidate, earlier: list[_Pending | CannotRefine] | int) -> _Pending:
        """Check every obligation of ``cand``; its attempt is numbered as if the ``earlier``
        candidates (of its batch, or a count) were already recorded."""
        g, result = self.graph, self.result
        rep = verify_step(g, cand.graph, cand.witness, self.config.verify_timeout_ms)
        step = len(self.chain.steps) + 1
        att = Attempt(
            step,
            cand.edge,
            cand.procedure,
            cand.description,
            rep.ok,
            failure=rep.failure,
            obligations=len(rep.results),
            verify_seconds=rep.seconds,
            p_before=baseline(result, g, cand),
            route=cand.route,
            details=cand.details,
        )
        if not isinstance(earlier, int):
            earlier = sum(isinstance(b, _Pending) for b in earlier)
        i = sum(a.step == step for a in self.attempts) + earlier
        if rep.ok:
            self.log(
                f"  {cand.procedure}: verified ({len(rep.results)} obligations, "
                f"{rep.seconds:.2f} s); training {', '.join(f'{a}->{b}' for a, b in cand.train)}"
            )
        return _Pending(cand, rep, att, f"step{step}.{i + 1}-{cand.procedure}")

    def _train(self, todo: list[_Pending]) -> list[LearnResult | JobFailed]:
        """Train the verified candidates: here, one after another, or as jobs on the executor;
        a candidate alone is trained here, where its learner has the executor for its edges
        (a route's parallel chains). Each is scored by its route alone, so the edges past it
        wait (``scope``)."""
        calls = [(p.cand.graph, self._kw(p.cand, p.label, scoped=True)) for p in todo]
        if self.executor is None or isinstance(self.executor, SerialExecutor) or len(todo) == 1:
            return [self.learner.learn(g, self.factory, **kw) for g, kw in calls]
        if len(todo) > 1:
            self.log(f"  training {len(todo)} candidates at once on {self.executor.describe()}")
        return self.executor.map([self.learner.job(g, self.factory, **kw) for g, kw in calls])

    def _kw(self, cand: Candidate, label: str, done: Any = None, scoped: bool = False) -> Any:
        """A candidate's learn call (with ``done``'s policies; ``scoped``: its route's edges)."""
        reuse = reusable(self.result, self.graph, cand.graph, cand.train)
        return {
            "reuse": reuse | (done.policies if done is not None else {}),
            "label": label,
            "switches": [*chain_switches(self.chain.steps), *candidate_switch(cand)],
            "horizons": {**chain_horizons(self.chain.steps), **candidate_horizons(cand)},
            "end_to_end": False,
            "scope": {*cand.train, *cand.route} if scoped else None,
        }

    def _settle(self, b: _Pending | CannotRefine) -> Trial | None:
        """Record one outcome of a batch, in its turn."""
        if isinstance(b, CannotRefine):
            self.log(f"  {b.procedure}: cannot refine ({b.reason})")
            return None
        cand, att, res = b.cand, b.attempt, b.result
        self.attempts.append(att)
        if not b.rep.ok:
            self.log(f"  {cand.procedure}: REJECTED by verification: {b.rep.failure}")
        elif isinstance(res, JobFailed):
            att.failure = f"training failed: {res}"
            self.log(f"  {cand.procedure}: {att.failure} (the run goes on)")
        elif res is not None:
            att.p_after = route_success(res, cand.route, self.graph, candidate_switch(cand))
            att.timesteps = res.total_timesteps
            att.seconds = att.verify_seconds + res.total_seconds
            now, then = versus(att.p_after, att.p_before)
            self.log(f"  {cand.procedure}: route success {now} (was {then})")
        self.hooks.on_attempt(self, att)
        if isinstance(res, JobFailed) or res is None:
            return None
        return Trial(cand, b.rep, res, att, b.label)


@dataclass(eq=False)
class _Pending:
    """A candidate verified (or rejected) and, once its batch is trained, its learning result."""

    cand: Candidate
    rep: StepReport
    attempt: Attempt
    label: str
    result: LearnResult | JobFailed | None = None


def autospec(
    graph: AbstractGraph,
    factory: EdgeEnvFactory,
    learner: LearnerLike,
    config: RefineConfig,
    log: Log = _LOG.info,
    hooks: RunHooks | None = None,
) -> RefinementRun:
    """Learn ``graph`` with ``learner``, then run the verified refinement loop on it."""
    log(f"learning the coarse specification with {learner.name} ...")
    initial = learner.learn(graph, factory)
    return RefinementRun(
        factory, learner, config, CertifiedChain(graph), initial, hooks=hooks, log=log
    ).run()
