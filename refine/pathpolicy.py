"""A run's path policy, loaded from its directory and used on its environment.

The path policy follows the best path of the final graph edge by edge (the hand-over machine of
:mod:`spectrl.pathfollow`): each edge policy observes the environment's features and its edge's
target point, and hands over at the first state in the next vertex's region. :class:`PathPolicy`
does the bookkeeping the learners do (observation scaling, target points, switching edges by
region membership), so a user calls :meth:`PathPolicy.predict` on raw observations, or
:meth:`PathPolicy.rollout` to measure end-to-end success as the run did.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from envs.types import FloatArray
from refine.chainfile import read_chain
from refine.config import RunConfig
from refine.learn import EdgePolicy, load_policies, run_path
from refine.learn.path import PathRollouts
from refine.learn.plan import Plan, Switch
from refine.learn.unstick import unsticker
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.pathfollow import PathFollower
from spectrl.specfile import Spec


class PathPolicy:
    """The path policy of a run: ``predict`` one raw observation at a time (call ``reset`` at
    the start of each episode), or ``rollout`` many episodes on the run's environment.

    For a third-party environment (a spec with an ``[env]`` table) ``predict`` takes the
    environment's own observation; for the toolkit's scenarios it takes the spec-space state
    (the rooms' ``(x, y)``, Panda's end effector).
    """

    def __init__(
        self,
        graph: AbstractGraph,
        path: tuple[str, ...],
        policies: dict[EdgeKey, EdgePolicy],
        spec: Spec,
        target: str,
        config: dict[str, Any],
        switches: tuple[Switch, ...] = (),
    ) -> None:
        self.graph, self.path, self.spec, self.target = graph, path, spec, target
        bad = [s.at for s in switches if not s.holds(graph)]
        if bad:
            raise AutoSpecError(f"the switches at {bad} name edges that are not in the graph")
        #: the best path, and at each switch the chain each run's state selects
        self.plan = Plan.along(path, switches)
        self.edges, self._first, self._next = self.plan.follow()
        missing = [e for e in self.edges if e not in policies]
        if missing:
            raise AutoSpecError(f"no saved policy for the edges {missing} of the best path")
        self.policies = {e: policies[e] for e in self.edges}
        self.config = config
        #: each edge's horizon: the one its policy was trained with
        self.horizons = {e: p.horizon for e, p in self.policies.items()}
        self.horizon = max(self.horizons.values())
        self.deterministic = bool(config.get("deterministic", False))
        # an export from before --unstick has neither option: the run's defaults
        options = RunConfig(
            unstick=int(config.get("unstick", RunConfig.unstick)),
            unstick_steps=int(config.get("unstick_steps", RunConfig.unstick_steps)),
            seed=int(config.get("seed", 0)),
            layout=int(config.get("layout", RunConfig.layout)),
        )
        self.unstick = options.learn_config().unstick
        self.layout = options.layout_seed  # the world the run learned in (random100's layout)
        self._observe = self._observer()
        self.reset()

    def _observer(self) -> Any:
        table = self.spec.env_table
        if table is None:
            return None
        from envs.thirdparty import make_env, observer_for

        _, env = make_env(table)
        try:
            return observer_for(table, env.observation_space, self.spec.dim)[0]
        finally:
            env.close()

    # -- one observation at a time ------------------------------------------------------------
    def reset(self) -> None:
        """Start a new episode on the first edge of the path (of the chain the first state
        selects, where the path starts at a switch)."""
        self.follow = self._follower(None)
        space = self.policies[self.edges[0]].model.action_space
        self._free = unsticker(self.unstick, 1, space, int(self.config.get("seed", 0)))
        self._started = False

    def _follower(self, state: FloatArray | None) -> PathFollower:
        e = self.edges
        start = None if self._first is None or state is None else self._first(state[None])
        return PathFollower(
            [self.graph.vertices[v] for _, v in e],
            [self.graph.edges[x] for x in e],
            [self.horizons[x] for x in e],
            1,
            self._next,
            start,
        )

    @property
    def edge(self) -> EdgeKey | None:
        """The edge being followed (None once the path is complete or the run failed)."""
        i = int(self.follow.segment[0])
        return self.edges[i] if self.follow.alive[0] and i < len(self.edges) else None

    @property
    def done(self) -> bool:
        return not bool(self.follow.alive[0])

    @property
    def completed(self) -> bool:
        return bool(self.follow.completed[0])

    def features(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        """The policy features and the spec-space state of one observation."""
        if self._observe is not None:
            f, s = self._observe(obs)
            return np.asarray(f, np.float64), np.asarray(s, np.float64)
        s = np.asarray(obs, np.float64).reshape(-1)[: self.spec.dim]
        return s, s

    def _policy_obs(self, feats: FloatArray, state: FloatArray, e: EdgeKey) -> NDArray[Any]:
        tp = self.policies[e].target_point
        if self._observe is None and self.spec.dim == 2:  # the rooms' (x, y, angle, distance)
            from envs.rooms.dynamics import observations

            return observations(state[None], np.asarray(tp)[None])
        return np.concatenate([feats, tp])[None].astype(np.float32)

    def predict(self, obs: Any, deterministic: bool | None = None) -> NDArray[np.float32]:
        """The action for one observation; hands over to the next edge when the state enters
        its target. After the path is complete (or failed) the last edge's policy keeps acting."""
        feats, state = self.features(obs)
        if not self._started:  # a switch at the source picks its chain by the first state
            self.follow, self._started = self._follower(state), True
        self.follow.observe(state[None])
        i = min(int(self.follow.segment[0]), len(self.edges) - 1)
        e = self.edges[i]
        det = self.deterministic if deterministic is None else deterministic
        act: NDArray[np.float32] = self.policies[e].act(self._policy_obs(feats, state, e), det)
        if self._free is not None:
            act = self._free(state[None], act)
        self.follow.tick()
        return act[0]

    # -- many episodes on the run's environment -----------------------------------------------
    def rollout(
        self, n: int | None = None, seed: int | None = None, deterministic: bool | None = None
    ) -> Rollout:
        """``n`` episodes (default: the run's ``n_eval``) of the path policy from the
        environment's initial states, judged by the monitor on the final graph (``ζ ⊨ G``), as
        the run measured end-to-end success. ``seed`` defaults to the seed of the run's own
        measurement: with deterministic actions the run's number comes back exactly."""
        from refine.app import resolve
        from refine.learn import edge_seed

        det = self.deterministic if deterministic is None else deterministic
        if n is None:
            n = int(self.config.get("n_eval", 100))
        if seed is None:
            seed = edge_seed(int(self.config.get("seed", 0)), ("", ""), "path")
        with tempfile.TemporaryDirectory() as tmp:
            target = self.target
            if not _is_scenario(target):
                target = str(Path(tmp) / f"{self.spec.name}.toml")
                self.spec.save(target)
            factory = resolve(target, self.layout).factory
            try:
                tps = {e: p.target_point for e, p in self.policies.items()}
                ro = run_path(
                    factory,
                    self.graph,
                    self.plan,
                    self.policies,
                    tps,
                    n,
                    seed,
                    self.horizons,
                    det,
                    self.unstick,
                )
            finally:
                close = getattr(factory, "close", None)
                if close is not None:
                    close()
        return Rollout(ro)


def _is_scenario(target: str) -> bool:
    from envs.scenarios import SCENARIOS
    from envs.scenarios.ids import PANDA_NAMES, ROOMS_IDS

    return target in SCENARIOS or target in ROOMS_IDS or target in PANDA_NAMES


@dataclass(frozen=True)
class Rollout:
    """End-to-end runs of a path policy: ``p_hat`` and its 95% Wilson interval ``ci``."""

    runs: PathRollouts

    @property
    def n(self) -> int:
        return self.runs.n

    @property
    def p_hat(self) -> float:
        return self.runs.p_hat

    @property
    def ci(self) -> tuple[float, float]:
        return self.runs.ci95()

    @property
    def trajectories(self) -> tuple[FloatArray, ...]:
        return self.runs.trajectories


def load_policy(run_dir: str | Path) -> PathPolicy:
    """The final path policy of a run directory: the best path of its last graph (re-checked
    with its certificates), the saved edge policies along it and the run's options."""
    d = Path(run_dir)
    chain = read_chain(d / "certified.json")
    try:
        summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise AutoSpecError(f"{d}: cannot read summary.json: {exc}") from exc
    final = summary.get("final") or {}
    path = final.get("best_path")
    if not path:
        raise AutoSpecError(f"{d}: the run found no path from the source to a final vertex")
    if chain.spec is None:
        raise AutoSpecError(f"{d}/certified.json records no spec")
    try:
        switches = tuple(Switch.from_json(s) for s in final.get("switches") or [])
    except AutoSpecError as exc:
        raise AutoSpecError(f"{d}/summary.json: final.switches: {exc}") from exc
    return PathPolicy(
        chain.final,
        tuple(path),
        load_policies(d / "policies"),
        chain.spec,
        str(chain.meta.get("target", "")),
        chain.meta,
        switches,
    )
