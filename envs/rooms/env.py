"""Single continuous rooms environment (Gymnasium)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.errors import EnvError
from envs.rooms.dynamics import is_free, observations, step_states_blocked
from envs.rooms.layout import RoomsLayout
from envs.types import FloatArray, Sampler, TaskFn, check_task_output

#: Where episodes start (or which target they get): None = the layout's default; a ``(2,)``
#: point; for the batched env also an ``(num_envs, 2)`` array (row k for env k); or a sampler
#: ``(rng, n) -> (n, 2)`` called with the env's own generator at every reset.
PointSource = Sampler | NDArray[np.floating[Any]] | tuple[float, float] | list[float] | None


def as_point(name: str, value: object) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,):
        raise EnvError(f"{name} must be a point of shape (2,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise EnvError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def check_point_source(name: str, src: PointSource, num_envs: int | None) -> PointSource:
    """Validate a :data:`PointSource` (arrays become float64 copies)."""
    if src is None or callable(src):
        return src
    arr = np.asarray(src, dtype=np.float64)
    if arr.shape == (2,) or (num_envs is not None and arr.shape == (num_envs, 2)):
        if not np.all(np.isfinite(arr)):
            raise EnvError(f"{name} must be finite")
        return arr.copy()
    expected = "(2,)" if num_envs is None else f"(2,) or ({num_envs}, 2)"
    raise EnvError(
        f"{name} must be None, a sampler or an array of shape {expected}; got shape {arr.shape}"
    )


def draw_point(
    name: str, src: PointSource, rng: np.random.Generator, index: int, default: tuple[float, float]
) -> FloatArray:
    """The point for env ``index`` from a validated :data:`PointSource`."""
    if src is None:
        return np.asarray(default, dtype=np.float64)
    if callable(src):
        out = np.asarray(src(rng, 1), dtype=np.float64)
        if out.shape != (1, 2):
            raise EnvError(f"{name} sampler must return shape (1, 2) for n=1, got {out.shape}")
        return as_point(name, out[0])
    arr = np.asarray(src)
    return as_point(name, arr if arr.ndim == 1 else arr[index])


def draw_points(
    name: str,
    src: PointSource,
    rngs: Sequence[np.random.Generator],
    index: Sequence[int],
    default: tuple[float, float],
) -> FloatArray:
    """The points for envs ``index`` (env ``index[i]`` drawing with ``rngs[i]``): row ``i`` is
    ``draw_point(name, src, rngs[i], index[i], default)``, but a sampler with a ``draw_each``
    method draws them all in one call."""
    if src is None:
        return np.tile(np.asarray(default, dtype=np.float64), (len(index), 1))
    if callable(src):
        each = getattr(src, "draw_each", None)
        if each is None:
            return np.stack([draw_point(name, src, r, 0, default) for r in rngs])
        out = np.asarray(each(rngs), dtype=np.float64)
        if out.shape != (len(index), 2) or not np.all(np.isfinite(out)):
            raise EnvError(f"{name} sampler's draw_each must return finite ({len(index)}, 2)")
        return out
    arr = np.asarray(src, dtype=np.float64)
    return np.tile(arr, (len(index), 1)) if arr.ndim == 1 else arr[list(index)]


def check_targets(layout: RoomsLayout, targets: FloatArray) -> None:
    """:func:`check_target` for each row of ``targets``."""
    (x0, y0), (x1, y1) = layout.extent
    x, y = targets[:, 0], targets[:, 1]
    bad = np.flatnonzero(~((x0 <= x) & (x <= x1) & (y0 <= y) & (y <= y1)))
    if len(bad):
        check_target(layout, targets[bad[0]])


def check_all_free(layout: RoomsLayout, states: FloatArray, what: str) -> None:
    """:func:`check_free` for each row of ``states``, in one wall test."""
    bad = np.flatnonzero(~is_free(layout, states))
    if len(bad):
        check_free(layout, states[bad[0]], what)


def check_target(layout: RoomsLayout, target: FloatArray) -> None:
    (x0, y0), (x1, y1) = layout.extent
    if not (x0 <= target[0] <= x1 and y0 <= target[1] <= y1):
        raise EnvError(f"target {target.tolist()} is outside the map {layout.extent}")


def check_free(layout: RoomsLayout, state: FloatArray, what: str) -> None:
    if not bool(is_free(layout, state[None])[0]):
        raise EnvError(
            f"{what} {state.tolist()} is not in the free space of layout {layout.name!r}"
        )


def observation_space(layout: RoomsLayout) -> gym.spaces.Box:
    (x0, y0), (x1, y1) = layout.extent
    pi = np.float32(np.pi)
    low = np.array([x0, y0, -pi, 0.0], dtype=np.float32)
    diag = np.float32(np.hypot(x1 - x0, y1 - y0) * (1 + 1e-6))
    high = np.array([x1, y1, pi, diag], dtype=np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


def action_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class RoomsEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Continuous n-rooms navigation.

    * state (``env.unwrapped.state``): ``(x, y)`` float64, the coordinates regions live in;
    * observation: ``(x, y, angle to target, distance to target)`` float32;
    * action: ``(speed, heading)`` in ``[-1, 1]^2``, scaled as in :mod:`envs.rooms.dynamics`;
    * reward 0 and no termination unless ``task`` is given (:class:`envs.rooms.task.TaskFn`);
      truncated after ``max_episode_steps`` (default ``layout.horizon``) steps;
    * ``reset(seed=..., options={"state": s, "target": t})``: both keys optional; otherwise the
      start comes from ``start`` and the target from ``target`` (see :data:`PointSource`).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        layout: RoomsLayout,
        *,
        task: TaskFn | None = None,
        max_episode_steps: int | None = None,
        start: PointSource = None,
        target: PointSource = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(layout, RoomsLayout):
            raise EnvError(f"layout must be a RoomsLayout, got {type(layout).__name__}")
        self.layout = layout
        self.task = task
        self.max_episode_steps = int(
            layout.horizon if max_episode_steps is None else max_episode_steps
        )
        if self.max_episode_steps < 1:
            raise EnvError("max_episode_steps must be >= 1")
        self.start_source = check_point_source("start", start, None)
        self.target_source = check_point_source("target", target, None)
        if render_mode not in (None, "rgb_array"):
            raise EnvError(f"unsupported render_mode {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space: gym.spaces.Box = observation_space(layout)  # type: ignore[assignment]
        self.action_space: gym.spaces.Box = action_space()  # type: ignore[assignment]
        self.state = np.asarray(layout.start_point, dtype=np.float64)
        self.target = np.asarray(layout.target_point, dtype=np.float64)
        self.steps = 0
        self._trajectory: list[FloatArray] = []

    # -- configuration ----------------------------------------------------------------------
    def set_start(self, start: PointSource) -> None:
        """Where later resets (without ``options["state"]``) start."""
        self.start_source = check_point_source("start", start, None)

    def set_target(self, target: PointSource) -> None:
        """Target for later resets (without ``options["target"]``)."""
        self.target_source = check_point_source("target", target, None)

    def set_task(self, task: TaskFn | None) -> None:
        self.task = task

    # -- gymnasium API ----------------------------------------------------------------------
    def _obs(self) -> NDArray[np.float32]:
        return observations(self.state[None], self.target[None])[0]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"state", "target"}
        if unknown:
            raise EnvError(f"unknown reset options {sorted(unknown)}")
        if "state" in options:
            state = as_point("options['state']", options["state"])
        else:
            state = draw_point(
                "start", self.start_source, self.np_random, 0, self.layout.start_point
            )
        check_free(self.layout, state, "start state")
        if "target" in options:
            target = as_point("options['target']", options["target"])
        else:
            target = draw_point(
                "target", self.target_source, self.np_random, 0, self.layout.target_point
            )
        check_target(self.layout, target)
        self.state, self.target, self.steps = state, target, 0
        self._trajectory = [state.copy()]
        return self._obs(), {"state": state.copy()}

    def step(self, action: object) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        act = np.asarray(action, dtype=np.float64).reshape(1, -1)
        if act.shape != (1, 2):
            raise EnvError(f"action must have 2 components, got {act.size}")
        prev = self.state[None]
        nxt, blocked = step_states_blocked(self.layout, prev, act)
        reward, terminated = 0.0, False
        if self.task is not None:
            rew, term = check_task_output(self.task(prev, nxt), 1)
            reward, terminated = float(rew[0]), bool(term[0])
        self.state = nxt[0]
        self.steps += 1
        self._trajectory.append(self.state.copy())
        truncated = self.steps >= self.max_episode_steps and not terminated
        info = {"state": self.state.copy(), "blocked": bool(blocked[0])}
        return self._obs(), reward, terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        from envs.rooms.render import render_rgb

        return render_rgb(
            self.layout, trajectories=[np.asarray(self._trajectory)], targets=[self.target.tolist()]
        )
