"""The small interface through which the learners talk to environments.

``spectrl`` never imports ``envs``; an environment package implements :class:`EdgeEnvFactory`
(the project's rooms scenarios do so in :mod:`envs.adapters`). States are always the coordinates
the regions live in ("spec space"), ``(N, state_dim)`` float64 arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv

from envs.types import FloatArray, Sampler, TaskFn
from spectrl.graph import EdgeKey
from spectrl.regions import Region


class BatchPolicy(Protocol):
    def act(self, obs: NDArray[np.float32], deterministic: bool = True) -> NDArray[np.float32]: ...


@runtime_checkable
class EdgeEnvFactory(Protocol):
    """Builds batched environments that start from given spec-space states.

    * ``make`` returns an SB3 :class:`VecEnv` of ``num_envs`` envs. Each env resets to a start
      drawn from ``starts`` (a sampler, called with that env's own generator at each reset, or an
      ``(num_envs, state_dim)`` array: row ``k`` for env ``k``), observes ``target`` (the
      observation is built relative to it), is rewarded and terminated by ``task`` (``None``: no
      reward, no termination) and is truncated after ``max_episode_steps``; done envs reset
      automatically (SB3 convention), the state each ended in kept in its step info
      (``"terminal_state"``, read by :func:`stepped`). ``seed`` makes it reproducible.
    * ``states(venv)``: the current spec-space states of all envs, ``(num_envs, state_dim)``.
    * ``set_targets(venv, targets)``: change the observed target of every env now
      (``(num_envs, state_dim)``) and return the current observations under the new targets;
      used when a path policy switches edges.
    """

    @property
    def state_dim(self) -> int: ...

    @property
    def horizon(self) -> int:
        """Episode length of the task as the environment defines it (steps)."""
        ...

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray] | None:
        """A box containing every reachable state, or ``None`` (used to centre unbounded
        target regions)."""
        ...

    def initial_states(self, rng: np.random.Generator, n: int) -> FloatArray: ...

    def make(
        self,
        num_envs: int,
        *,
        task: TaskFn | None,
        starts: Sampler | FloatArray,
        target: FloatArray,
        seed: int | None,
        max_episode_steps: int,
    ) -> VecEnv: ...

    def states(self, venv: VecEnv) -> FloatArray: ...

    def set_targets(self, venv: VecEnv, targets: FloatArray) -> NDArray[np.float32]: ...


def stepped(
    factory: EdgeEnvFactory, venv: VecEnv, dones: NDArray[np.bool_], infos: Sequence[dict[str, Any]]
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The states after a step of ``venv`` (its ``dones`` and ``infos``) and the envs whose
    episodes ended at it. Those have already been reset, so their rows are the states they
    ended in: a run is judged on the state its environment ended it in (a goal that ends the
    episode counts), and on nothing after it."""
    states = factory.states(venv)
    over = np.asarray(dones, dtype=bool).copy()
    for k in np.flatnonzero(over).tolist():
        final = infos[k].get("terminal_state")
        if final is not None:
            states[k] = final
    return states, over


# ---------------------------------------------------------------------------- replay extension
@dataclass(frozen=True, eq=False)
class PrefixEdge:
    """One edge of a replayed prefix path: run ``policy`` (observing ``target_point``) until a
    state is in ``target``; the replay fails if a state leaves ``safe`` first, the environment
    ends its episode, or ``horizon`` steps pass."""

    edge: EdgeKey
    policy: BatchPolicy
    target: Region
    safe: Region
    target_point: FloatArray
    horizon: int
    deterministic: bool = True


#: The path policy from the source to a vertex, edge by edge (empty: start at the source).
Prefix = tuple[PrefixEdge, ...]


@runtime_checkable
class ReplayEdgeEnvFactory(EdgeEnvFactory, Protocol):
    """Optional extension of :class:`EdgeEnvFactory` for environments that cannot restore a
    state (docs/DESIGN.md §7). A factory with ``replays = True`` also accepts a :data:`Prefix` as
    ``starts`` of :meth:`make`: each env then resets by resetting the underlying environment and
    replaying the prefix path policy, handing over to the edge policy once the prefix's last
    target is reached. The learners pass a prefix instead of a start sampler for every vertex
    but the source; array starts and samplers may be ignored (the environment's own initial
    state is used), and :meth:`states` reports where each env actually is. Learners check the
    flag with ``getattr(factory, "replays", False)``."""

    replays: bool

    def make(
        self,
        num_envs: int,
        *,
        task: TaskFn | None,
        starts: Sampler | FloatArray | Prefix,
        target: FloatArray,
        seed: int | None,
        max_episode_steps: int,
    ) -> VecEnv: ...


def replays(factory: object) -> bool:
    """Whether ``factory`` starts non-source edges by replaying a prefix path policy."""
    return bool(getattr(factory, "replays", False))


class FactoryBase:
    """The part every factory shares: spec-space dimension, horizon and bounds, validated once.
    Subclasses add ``initial_states``, ``make``, ``states`` and ``set_targets``."""

    def __init__(
        self, state_dim: int, horizon: int, bounds: tuple[FloatArray, FloatArray] | None
    ) -> None:
        from spectrl.errors import LearnError

        if int(state_dim) < 1:
            raise LearnError(f"state_dim must be >= 1, got {state_dim}")
        if int(horizon) < 1:
            raise LearnError(f"horizon must be >= 1, got {horizon}")
        self._state_dim = int(state_dim)
        self._horizon = int(horizon)
        self._bounds = (
            None
            if bounds is None
            else (np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64))
        )

    @property
    def state_dim(self) -> int:
        return self._state_dim

    @property
    def horizon(self) -> int:
        return self._horizon

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray] | None:
        return self._bounds
