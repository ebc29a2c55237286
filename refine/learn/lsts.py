"""LSTS (Shukla et al., ICAPS 2024): a teacher picks which edge to train next.

The active set starts as the source's out-edges. Each round the teacher picks an active edge
ε-greedily on its learning progress ``Q(e) = |Δ p̂(e)|`` (the change of the check estimate over
the edge's last training chunk; untried edges have ``Q = 1`` so each is tried early), trains it
for one chunk (``eval_every`` timesteps) and updates ``Q``. An edge whose check estimate reaches
``threshold`` is learned: its siblings into the same target leave the active set and the edges
out of the target enter it, starting from the states the learned edge reached. The run stops
when a final vertex is learned, the active set is empty or ``total_timesteps`` are spent; an
edge leaves the active set once it has had ``edge_timesteps``, or ``give_up`` timesteps without
ever reaching its target (see :class:`~refine.learn.base.LearnConfig`). The chains of a switch
(:mod:`refine.learn.plan`) each serve their own runs: every one is trained to its end, and a
vertex keeps the start states of the chain that learned it first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from refine.learn.base import Learner
from refine.learn.config import LearnConfig
from refine.learn.policy import EdgePolicy
from refine.learn.result import edge_seed
from refine.learn.session import Session
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey


class LSTS(Learner):
    name = "lsts"

    def __init__(
        self,
        config: LearnConfig | None = None,
        *,
        epsilon: float = 0.1,
        threshold: float = 0.9,
        total_timesteps: int | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(config, **overrides)
        if not 0.0 <= epsilon <= 1.0:
            raise LearnError(f"LSTS epsilon must be in [0, 1], got {epsilon}")
        if not 0.0 < threshold <= 1.0:
            raise LearnError(f"LSTS threshold must be in (0, 1], got {threshold}")
        if total_timesteps is not None and total_timesteps < 1:
            raise LearnError(f"LSTS total_timesteps must be >= 1, got {total_timesteps}")
        self.epsilon = epsilon
        self.threshold = threshold
        self.total_timesteps = total_timesteps

    def _run(self, session: Session, reuse: dict[EdgeKey, EdgePolicy]) -> None:
        g = session.graph
        cfg = session.config
        budget = self.total_timesteps or cfg.edge_timesteps * max(len(g.edges), 1)
        rng = np.random.default_rng(edge_seed(cfg.seed, ("", ""), "teacher"))
        learned_vertices: set[str] = {g.source}
        session.set_starts(g.source, None)
        active: list[EdgeKey] = []
        q: dict[EdgeKey, float] = {}
        last: dict[EdgeKey, float] = {}
        # a switch's chains each serve their own runs: all are trained to their ends
        chained = {e for sw in session.switches for e in sw.edges}
        closed: set[EdgeKey] = set()

        def learn_vertex(e: EdgeKey) -> None:
            v = e[1]
            closed.add(e)
            if v in learned_vertices:  # another chain got there first: its starts stay
                return
            learned_vertices.add(v)
            session.set_starts(v, session.rollouts[e].reached_states, e)
            active[:] = [a for a in active if a[1] != v or a in chained]
            open_edges(v)

        def open_edges(u: str) -> None:
            for v in sorted(g.successors(u)):
                e = (u, v)
                if (v in learned_vertices and e not in chained) or e in active or e in closed:
                    continue
                if e in reuse:  # evaluate once from the new starts; never trained
                    session.reuse(e, reuse[e])
                    ro = session.final_eval(e)
                    if ro.p_hat >= self.threshold:
                        learn_vertex(e)
                    continue
                active.append(e)
                q[e] = 1.0

        open_edges(g.source)
        while active and session.global_steps < budget:
            if learned_vertices & g.finals:  # only the chains still waiting go on
                active[:] = [a for a in active if a in chained]
                if not active:
                    break
            if rng.random() < self.epsilon:
                e = active[int(rng.integers(len(active)))]
            else:
                e = max(active, key=lambda a: q[a])
            p = session.train_chunk(e, cfg.eval_every)
            q[e] = abs(p - last.get(e, 0.0))
            last[e] = p
            if p >= self.threshold:
                session.final_eval(e)
                active.remove(e)
                learn_vertex(e)
            elif session.timesteps.get(e, 0) >= cfg.edge_timesteps or (
                cfg.give_up is not None
                and session.timesteps.get(e, 0) >= cfg.give_up
                and session.never_reached(e)
            ):
                active.remove(e)
                closed.add(e)
                session.final_eval(e)
        for e in session.policies:
            if e not in session.rollouts:
                session.final_eval(e)
