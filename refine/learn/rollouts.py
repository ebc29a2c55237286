"""Edge rollouts and their outcomes in the monitor convention of :mod:`spectrl.graph`.

An edge ``u → v`` is traversed on ``ζ[0..j]`` when ``ζ[j] ∈ β(v)`` and ``ζ[t] ∈ β(u → v)`` for
``0 <= t < j``. With ``f`` the first index outside ``β(u → v)``: success iff some ``j <= min(f, H)``
has ``ζ[j] ∈ β(v)`` (``H`` the edge horizon in steps); ``reach_index`` is the least such ``j``.
Otherwise the run left the safe set if ``f <= H`` (``exit_index = f``) or timed out. Stored
trajectories end at the reach index, the exit index or ``H``, whichever comes first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from envs.edge import BatchPolicy, EdgeEnvFactory, Prefix, ReplayEdgeEnvFactory, stepped
from envs.types import BoolArray, FloatArray
from refine.learn.seeding import seeded
from refine.learn.stats import wilson_interval
from refine.learn.unstick import Unstick, unsticker
from spectrl.errors import LearnError
from spectrl.graph import EdgeKey
from spectrl.regions import Region
from spectrl.types import IntArray

__all__ = [
    "BatchPolicy",
    "EdgeRollouts",
    "IntArray",
    "edge_outcome",
    "make_rollouts",
    "outcomes",
    "run_edge",
]


@dataclass(frozen=True, eq=False)
class EdgeRollouts:
    """``N`` rollouts of one edge policy (trajectories in spec space, row 0 = the start)."""

    edge: EdgeKey
    trajectories: tuple[FloatArray, ...]
    success: BoolArray
    left_safe: BoolArray
    reach_index: IntArray
    exit_index: IntArray
    horizon: int

    @property
    def n(self) -> int:
        return len(self.trajectories)

    @property
    def starts(self) -> FloatArray:
        return np.array([t[0] for t in self.trajectories]).reshape(self.n, -1)

    @property
    def successes(self) -> int:
        return int(self.success.sum())

    @property
    def p_hat(self) -> float:
        return self.successes / self.n if self.n else 0.0

    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)

    @property
    def reached_states(self) -> FloatArray:
        """The states at which successful runs reached the target (DiRL's reach distribution)."""
        pts = [
            t[int(j)]
            for t, j, ok in zip(self.trajectories, self.reach_index, self.success, strict=True)
            if ok
        ]
        dim = self.trajectories[0].shape[1] if self.trajectories else 0
        return np.array(pts, dtype=np.float64).reshape(len(pts), dim)

    @property
    def exit_states(self) -> FloatArray:
        """The first unsafe state of each run that left the safe set."""
        pts = [
            t[int(j)]
            for t, j, bad in zip(self.trajectories, self.exit_index, self.left_safe, strict=True)
            if bad
        ]
        dim = self.trajectories[0].shape[1] if self.trajectories else 0
        return np.array(pts, dtype=np.float64).reshape(len(pts), dim)

    def summary(self) -> dict[str, object]:
        lo, hi = self.ci95()
        return {
            "n": self.n,
            "successes": self.successes,
            "p_hat": self.p_hat,
            "ci95": [lo, hi],
            "left_safe": int(self.left_safe.sum()),
        }


def outcomes(
    states: FloatArray, target: Region, safe: Region
) -> tuple[BoolArray, BoolArray, IntArray, IntArray, IntArray]:
    """Vectorised outcomes of ``N`` runs given as a ``(H+1, N, d)`` array: ``success``,
    ``left_safe``, ``reach_index``, ``exit_index`` (``-1`` when not applicable) and the index
    where each stored trajectory ends."""
    S = np.asarray(states, dtype=np.float64)
    if S.ndim != 3 or S.shape[0] == 0:
        raise LearnError(f"states must be a non-empty (H+1, N, d) array, got shape {S.shape}")
    T1, N, d = S.shape
    flat = S.reshape(T1 * N, d)
    in_t = target.contains(flat).reshape(T1, N)
    in_s = safe.contains(flat).reshape(T1, N)
    t_idx = np.arange(T1)[:, None]
    unsafe_any = (~in_s).any(axis=0)
    first_unsafe = np.where(unsafe_any, np.argmax(~in_s, axis=0), T1)
    ok = in_t & (t_idx <= first_unsafe[None, :])
    success = ok.any(axis=0)
    reach = np.where(success, np.argmax(ok, axis=0), -1)
    left = ~success & unsafe_any
    exit_ = np.where(left, first_unsafe, -1)
    end = np.where(success, reach, np.where(left, exit_, T1 - 1))
    return success, left, reach.astype(np.int64), exit_.astype(np.int64), end.astype(np.int64)


def edge_outcome(
    trajectory: FloatArray, target: Region, safe: Region, horizon: int | None = None
) -> tuple[bool, bool, int, int]:
    """``(success, left_safe, reach_index, exit_index)`` of one trajectory (first ``horizon``
    steps)."""
    Z = np.asarray(trajectory, dtype=np.float64)
    if horizon is not None:
        Z = Z[: horizon + 1]
    s, left, r, e, _ = outcomes(Z[:, None, :], target, safe)
    return bool(s[0]), bool(left[0]), int(r[0]), int(e[0])


def make_rollouts(
    edge: EdgeKey, states: FloatArray, target: Region, safe: Region, horizon: int | None = None
) -> EdgeRollouts:
    """:class:`EdgeRollouts` from a ``(T+1, N, d)`` state array (``horizon`` defaults to T)."""
    success, left, reach, exit_, end = outcomes(states, target, safe)
    trajs = tuple(np.array(states[: int(end[k]) + 1, k, :]) for k in range(states.shape[1]))
    H = states.shape[0] - 1 if horizon is None else int(horizon)
    return EdgeRollouts(edge, trajs, success, left, reach, exit_, H)


def run_edge(
    factory: EdgeEnvFactory,
    policy: BatchPolicy,
    edge: EdgeKey,
    target: Region,
    safe: Region,
    target_point: FloatArray,
    starts: FloatArray,
    horizon: int,
    seed: int,
    deterministic: bool = True,
    replay: Prefix | None = None,
    unstick: Unstick | None = None,
) -> EdgeRollouts:
    """Roll the edge policy out from each row of ``starts`` (one env per start, batched) for at
    most ``horizon`` steps; stops early once every run has reached or left the safe set.
    ``replay``: for a replaying factory (:class:`~envs.edge.ReplayEdgeEnvFactory`),
    start each env by replaying this prefix instead (``starts`` then only gives the number of
    runs and the dimension; the trajectories start where the replay handed over). ``unstick``:
    random actions for a run whose state has stopped changing (:mod:`refine.learn.unstick`)."""
    starts = np.asarray(starts, dtype=np.float64)
    n = len(starts)
    if n < 1:
        raise LearnError("need at least one start state to roll out an edge")
    if horizon < 1:
        raise LearnError(f"the edge horizon must be >= 1 step, got {horizon}")
    with seeded(seed):  # the policies' action draws depend on this run alone
        # a replaying factory takes the prefix as its starts (envs.edge)
        make: Callable[..., VecEnv] = (
            cast(ReplayEdgeEnvFactory, factory).make if replay is not None else factory.make
        )
        venv = make(
            n,
            task=None,
            starts=replay if replay is not None else starts,
            target=np.asarray(target_point),
            seed=seed,
            max_episode_steps=horizon + 1,
        )
        try:
            obs = np.asarray(venv.reset(), dtype=np.float32)
            S = np.empty((horizon + 1, n, starts.shape[1]))
            S[0] = factory.states(venv)
            ends = _Ends(n, target, safe)
            ends.observe(0, S[0])
            last = horizon
            free = unsticker(unstick, n, venv.action_space, seed)
            act = np.zeros((n, *np.shape(venv.action_space.sample())), dtype=np.float32)
            hold = getattr(venv, "hold", None)
            for t in range(1, horizon + 1):
                # only the runs still going act and move: the last few stragglers of a batch
                # used to cost a policy pass and a wall test over every run
                live = ~ends.done
                if not live.any():  # every run ended at its start
                    last = 0
                    break
                if hold is not None:
                    hold(ends.done)
                act[ends.done] = 0.0
                act[live] = policy.act(obs[live], deterministic)
                if free is not None:
                    act = free(S[t - 1], act, live)
                out = venv.step(act)
                obs = np.asarray(out[0], dtype=np.float32)
                S[t], over = stepped(factory, venv, out[2], out[3])
                ends.observe(t, S[t])
                ends.stop(t, over)  # the environment ended the episode: the run is over
                if ends.done.all():
                    last = t
                    break
        finally:
            venv.close()
    return ends.rollouts(edge, S, last, horizon)


class _Ends:
    """Each run's outcome as the rollout goes: its first state in the target (a success) or
    out of the safe set (it left), whichever comes first -- what :func:`outcomes` finds in the
    whole array, without testing the states after a run has ended."""

    def __init__(self, n: int, target: Region, safe: Region) -> None:
        self.target, self.safe = target, safe
        self.done = np.zeros(n, dtype=bool)
        self.success = np.zeros(n, dtype=bool)
        self.left = np.zeros(n, dtype=bool)
        self.end = np.zeros(n, dtype=np.int64)

    def observe(self, t: int, states: FloatArray) -> None:
        go = np.flatnonzero(~self.done)
        inside = self.target.contains(states[go])
        out = ~self.safe.contains(states[go])
        hit = inside | out
        k = go[hit]
        self.success[k] = inside[hit]
        self.left[k] = ~inside[hit]
        self.end[k] = t
        self.done[k] = True

    def stop(self, t: int, runs: BoolArray) -> None:
        """End ``runs`` at step ``t`` unless they have ended: neither reached nor left."""
        k = np.flatnonzero(runs & ~self.done)
        self.end[k] = t
        self.done[k] = True

    def rollouts(self, edge: EdgeKey, S: FloatArray, last: int, horizon: int) -> EdgeRollouts:
        end = np.where(self.done, self.end, last)
        trajs = tuple(np.array(S[: int(end[k]) + 1, k, :]) for k in range(len(end)))
        reach = np.where(self.success, self.end, -1).astype(np.int64)
        exit_ = np.where(self.left, self.end, -1).astype(np.int64)
        return EdgeRollouts(edge, trajs, self.success, self.left, reach, exit_, int(horizon))
