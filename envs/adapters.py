"""Adapters from the project's environments to the learners' interface
(:class:`envs.edge.EdgeEnvFactory`), and abstract graphs for the scenarios' specs."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv

from envs.edge import FactoryBase
from envs.errors import EnvError
from envs.rooms.dynamics import is_free, observations
from envs.rooms.layout import RoomsLayout
from envs.rooms.sampling import RegionSampler, as_boxes
from envs.rooms.vec_env import RoomsVecEnv
from envs.scenarios import PANDA_SPEC_FILE, Scenario, get_scenario
from envs.scenarios.ids import PANDA_NAMES
from envs.scenarios.specs import packaged_spec
from envs.types import FloatArray, Sampler, TaskFn
from spectrl.regions import Region


class FixedStart:
    """Every run starts at one point."""

    def __init__(self, point: FloatArray) -> None:
        self.point = np.asarray(point, np.float64)

    def __call__(self, rng: np.random.Generator, n: int) -> FloatArray:
        out: FloatArray = np.tile(self.point, (n, 1))
        return out


class RoomsEdgeEnvFactory(FactoryBase):
    """Batched rooms envs (:class:`RoomsVecEnv`) for edge training and rollouts; runs out of the
    source start from ``initial`` (a sampler, e.g. :class:`~envs.rooms.sampling.RegionSampler`)."""

    def __init__(self, layout: RoomsLayout, initial: Sampler, horizon: int | None = None) -> None:
        self.layout = layout
        self.initial = initial
        (x0, y0), (x1, y1) = layout.extent
        super().__init__(
            2,
            layout.horizon if horizon is None else horizon,
            (np.array([x0, y0], np.float64), np.array([x1, y1], np.float64)),
        )

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, horizon: int | None = None, initial: Region | None = None
    ) -> RoomsEdgeEnvFactory:
        """Starts uniform over the free part of ``initial`` (default: the scenario spec's
        initial region; the layout's default start if it has none)."""
        sampler: Sampler | None = (
            RegionSampler(scenario.layout, initial)
            if initial is not None
            else scenario.start_sampler()
        )
        if sampler is None:
            sampler = FixedStart(np.asarray(scenario.layout.start_point, np.float64))
        return cls(scenario.layout, sampler, horizon)

    def initial_states(self, rng: np.random.Generator, n: int) -> FloatArray:
        out: FloatArray = np.asarray(self.initial(rng, n), dtype=np.float64).reshape(n, 2)
        return out

    def startable(self, states: FloatArray) -> NDArray[np.bool_]:
        """Which states a run can start at: those in the free space, not in a wall."""
        return is_free(self.layout, states)

    def make(
        self,
        num_envs: int,
        *,
        task: TaskFn | None,
        starts: Sampler | FloatArray,
        target: FloatArray,
        seed: int | None,
        max_episode_steps: int,
    ) -> VecEnv:
        if callable(starts) and starts == self.initial_states:
            starts = self.initial  # a RegionSampler draws a batch of resets in one call
        return RoomsVecEnv(
            self.layout,
            num_envs,
            task=task,
            max_episode_steps=max_episode_steps,
            start=starts,
            target=np.asarray(target, np.float64),
            seed=seed,
        )

    def states(self, venv: VecEnv) -> FloatArray:
        if not isinstance(venv, RoomsVecEnv):
            raise EnvError(f"expected a RoomsVecEnv, got {type(venv).__name__}")
        out: FloatArray = venv.states.copy()
        return out

    def set_targets(self, venv: VecEnv, targets: FloatArray) -> NDArray[np.float32]:
        if not isinstance(venv, RoomsVecEnv):
            raise EnvError(f"expected a RoomsVecEnv, got {type(venv).__name__}")
        venv.set_targets(targets)
        return observations(venv.states, venv.targets)


class PandaEdgeEnvFactory(FactoryBase):
    """Batched Panda-wall envs (:class:`envs.panda.vec_env.PandaVecEnv`) for edge training and
    rollouts, in the 3-D end-effector spec space.

    Every vec env it makes steps the one simulated arm the factory owns (created on first use,
    closed by :meth:`close`); envs restore their own arm state before each step, so any number
    of them may be alive at once (in one thread). Initial states are uniform in the spec's
    ``START`` box; ``bounds`` is the workspace.
    """

    def __init__(
        self,
        horizon: int = 100,
        max_step: float = 0.03,
        margin: float = 0.01,
        initial: Region | None = None,
    ) -> None:
        from envs.panda.env import WORKSPACE

        super().__init__(
            3, horizon, (np.asarray(WORKSPACE[0], np.float64), np.asarray(WORKSPACE[1], np.float64))
        )
        self.max_step = float(max_step)
        self.margin = float(margin)
        if initial is None:
            spec = packaged_spec(PANDA_SPEC_FILE)
            initial = spec.regions[spec.initial or "START"]
        boxes = as_boxes(initial)
        if boxes is None or len(boxes) != 1:
            raise EnvError("the Panda spec's initial region must be one box")
        ((lo, hi),) = boxes
        self.start_lo, self.start_hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        self._arm: Any = None

    @property
    def arm(self) -> Any:
        if self._arm is None:
            from envs.panda.env import PandaWallEnv

            self._arm = PandaWallEnv(max_step=self.max_step, margin=self.margin)
        return self._arm

    def initial_states(self, rng: np.random.Generator, n: int) -> FloatArray:
        out: FloatArray = rng.uniform(self.start_lo, self.start_hi, size=(n, 3))
        return out

    def make(
        self,
        num_envs: int,
        *,
        task: TaskFn | None,
        starts: Sampler | FloatArray,
        target: FloatArray,
        seed: int | None,
        max_episode_steps: int,
    ) -> VecEnv:
        from envs.panda.vec_env import PandaVecEnv

        return PandaVecEnv(
            num_envs,
            starts=starts,
            target=np.asarray(target, np.float64),
            task=task,
            max_episode_steps=max_episode_steps,
            seed=seed,
            arm=self.arm,
        )

    def states(self, venv: VecEnv) -> FloatArray:
        from envs.panda.vec_env import PandaVecEnv

        if not isinstance(venv, PandaVecEnv):
            raise EnvError(f"expected a PandaVecEnv, got {type(venv).__name__}")
        out: FloatArray = venv.states.copy()
        return out

    def set_targets(self, venv: VecEnv, targets: FloatArray) -> NDArray[np.float32]:
        from envs.panda.vec_env import PandaVecEnv

        if not isinstance(venv, PandaVecEnv):
            raise EnvError(f"expected a PandaVecEnv, got {type(venv).__name__}")
        venv.set_targets(targets)
        return np.concatenate([venv.states, venv.targets], axis=1).astype(np.float32)

    def close(self) -> None:
        if self._arm is not None:
            self._arm.close()
            self._arm = None


def _scenario(name_or_id: str | Scenario, **kwargs: Any) -> Scenario:
    if isinstance(name_or_id, Scenario):
        return name_or_id
    from envs.scenarios.ids import ROOMS_IDS

    name = ROOMS_IDS.get(name_or_id, name_or_id)
    return get_scenario(name, **kwargs)


def edge_env_factory(
    scenario: str | Scenario,
    horizon: int | None = None,
    *,
    initial: Region | None = None,
    **kwargs: Any,
) -> RoomsEdgeEnvFactory | PandaEdgeEnvFactory:
    """The learners' env factory for a scenario: a rooms scenario (name, registered gymnasium id
    such as ``autospec/NineRooms-v0``, or a :class:`Scenario`; ``kwargs`` go to
    ``get_scenario``) or the Panda arm (``panda_wall``, ``autospec/PandaWall-v0``; ``kwargs``
    go to :class:`PandaEdgeEnvFactory`). ``initial``: the region runs out of the graph's source
    start in (default: the scenario spec's ``initial``)."""
    if isinstance(scenario, str) and scenario in PANDA_NAMES:
        extra = {} if horizon is None else {"horizon": horizon}
        return PandaEdgeEnvFactory(**extra, initial=initial, **kwargs)
    return RoomsEdgeEnvFactory.from_scenario(_scenario(scenario, **kwargs), horizon, initial)
