"""Helpers for gymnasium-robotics' mazes (PointMaze, AntMaze) as spec environments.

* :func:`set_xy` -- an ``[env].set_state``: put the agent at a spec-space ``(x, y)`` (its other
  joints at their initial pose) through MuJoCo's ``set_state(qpos, qvel)`` on the unwrapped
  agent env, and return the observation there; a PointMaze ball gets back the velocity it had
  when the state was visited, an ant starts at rest. With it, edges start from restored states
  instead of replaying the path policy (the fast path).
* :func:`xy` -- an ``[env].map`` function for AntMaze, whose ``observation`` part lacks the
  position: ``(x, y)`` is ``achieved_goal``; the policy then sees the whole observation.
* :func:`walls` / :func:`cell_box` -- the maze's wall cells and a free cell as ``(x, y)`` boxes,
  for pictures and for writing regions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from envs.types import FloatArray

Box2 = tuple[tuple[float, float], tuple[float, float]]


def _agent(env: Any) -> Any:
    u = env.unwrapped
    for name in ("point_env", "ant_env"):
        sim = getattr(u, name, None)
        if sim is not None:
            return u, sim
    raise TypeError(f"{type(u).__name__} is not a gymnasium-robotics maze (no point_env/ant_env)")


def set_xy(env: Any, state: FloatArray, observation: FloatArray | None = None) -> Any:
    """Restore the agent of a (just reset) maze env to ``state = (x, y)``, at rest -- or, for
    PointMaze read through ``observation`` (features ``(x, y, vx, vy)``, recorded when the state
    was visited), with the velocity it had there."""
    u, sim = _agent(env)
    qpos = np.array(sim.data.qpos, dtype=np.float64)
    qpos[:2] = np.asarray(state, np.float64)[:2]
    qvel = np.zeros_like(sim.data.qvel)
    if observation is not None and hasattr(u, "point_env") and len(observation) == 4:
        qvel[:2] = np.asarray(observation, np.float64)[2:4]
    sim.set_state(qpos, qvel)
    obs = sim._get_obs()
    return u._get_obs(obs[0] if isinstance(obs, tuple) else obs)


def xy(obs: Any) -> FloatArray:
    """``(x, y)`` of a maze observation (its ``achieved_goal``)."""
    out: FloatArray = np.asarray(obs["achieved_goal"], np.float64)[:2]
    return out


def _centre(maze_map: list[list[Any]], scale: float, row: int, col: int) -> tuple[float, float]:
    rows, cols = len(maze_map), len(maze_map[0])
    x = (col + 0.5) * scale - cols * scale / 2
    y = rows * scale / 2 - (row + 0.5) * scale
    return x, y


def cell_box(maze_map: list[list[Any]], row: int, col: int, scale: float = 1.0) -> Box2:
    """The ``(x, y)`` box of cell ``(row, col)`` (gymnasium-robotics' cell-to-xy convention)."""
    x, y = _centre(maze_map, scale, row, col)
    h = scale / 2
    return (x - h, y - h), (x + h, y + h)


def walls(maze_map: list[list[Any]], scale: float = 1.0) -> list[Box2]:
    """Every wall cell (``1``) as an ``(x, y)`` box."""
    return [
        cell_box(maze_map, r, c, scale)
        for r, row in enumerate(maze_map)
        for c, v in enumerate(row)
        if v == 1
    ]
