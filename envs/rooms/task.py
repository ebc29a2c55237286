"""Task hooks: vectorised reward/termination shared by the single and the batched env, and start/
target samplers.

A task is any callable ``task(prev_states, states) -> (reward, terminated)`` on ``(N, 2)`` float64
arrays returning ``(N,)`` float64 rewards and ``(N,)`` bools (see :class:`TaskFn`). The envs call it
once per step on the states before and after the move; without a task the reward is 0 and episodes
end only at the horizon. The learners package builds its edge tasks on this protocol;
:class:`BoxReachTask` is a small reference implementation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs.errors import EnvError
from envs.types import BoolArray, Box, FloatArray, Sampler


def _boxes_array(boxes: Sequence[Box]) -> tuple[FloatArray, FloatArray]:
    lo = np.asarray([b[0] for b in boxes], dtype=np.float64).reshape(len(boxes), -1)
    hi = np.asarray([b[1] for b in boxes], dtype=np.float64).reshape(len(boxes), -1)
    if lo.shape != hi.shape or not np.all(lo <= hi):
        raise EnvError("boxes must be (lo, hi) pairs with lo <= hi")
    return lo, hi


def in_boxes(points: FloatArray, boxes: Sequence[Box]) -> BoolArray:
    """Membership of each point in the union of closed boxes."""
    if len(boxes) == 0:
        return np.zeros(len(points), dtype=bool)
    lo, hi = _boxes_array(boxes)
    inside = np.all((points[:, None, :] >= lo[None]) & (points[:, None, :] <= hi[None]), axis=2)
    res: BoolArray = inside.any(axis=1)
    return res


def dist_to_boxes(points: FloatArray, boxes: Sequence[Box]) -> FloatArray:
    """Euclidean distance of each point to the union of closed boxes."""
    lo, hi = _boxes_array(boxes)
    d = np.maximum(np.maximum(lo[None] - points[:, None, :], points[:, None, :] - hi[None]), 0.0)
    res: FloatArray = np.sqrt((d * d).sum(axis=2)).min(axis=1)
    return res


@dataclass(frozen=True)
class BoxReachTask:
    """Reach a union of boxes while staying in a safe union of boxes.

    Reward per step: ``dist(prev) - dist(now)`` (progress towards the target) plus ``reach_bonus``
    on arrival and ``unsafe_penalty`` for each step in an unsafe state (outside ``safe``, if
    given). Terminated on reaching the target (and on an unsafe state if ``stop_on_unsafe``).
    """

    target: Sequence[Box]
    safe: Sequence[Box] | None = None
    reach_bonus: float = 10.0
    unsafe_penalty: float = -1.0
    stop_on_unsafe: bool = False

    def __call__(self, prev_states: FloatArray, states: FloatArray) -> tuple[FloatArray, BoolArray]:
        reward = dist_to_boxes(prev_states, self.target) - dist_to_boxes(states, self.target)
        reached = in_boxes(states, self.target)
        reward = reward + self.reach_bonus * reached
        term = reached.copy()
        if self.safe is not None:
            unsafe = ~in_boxes(states, self.safe)
            reward = reward + self.unsafe_penalty * unsafe
            if self.stop_on_unsafe:
                term |= unsafe
        return reward, term


def box_sampler(lo: Sequence[float], hi: Sequence[float]) -> Sampler:
    """Uniform samples from the box ``[lo, hi]`` (callers must make sure it lies in free space)."""
    lo_a = np.asarray(lo, dtype=np.float64)
    hi_a = np.asarray(hi, dtype=np.float64)

    def sample(rng: np.random.Generator, n: int) -> FloatArray:
        res: FloatArray = lo_a + rng.random((n, len(lo_a))) * (hi_a - lo_a)
        return res

    return sample


def choice_sampler(points: object) -> Sampler:
    """Uniform draws (with replacement) from a fixed set of points, e.g. states reached at a
    vertex (DiRL's edge start distribution)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or len(pts) == 0:
        raise EnvError(f"points must be a non-empty (M, d) array, got shape {pts.shape}")

    def sample(rng: np.random.Generator, n: int) -> FloatArray:
        res: FloatArray = pts[rng.integers(0, len(pts), size=n)]
        return res

    return sample
