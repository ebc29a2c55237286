"""Gymnasium ids (namespace ``autospec``), registered on ``import envs``.

Rooms ids take the keyword arguments of :meth:`envs.scenarios.base.Scenario.make_env`
(``task``, ``max_episode_steps``, ``random_start``, ``render_mode``); ``RandomHundredRooms``
also takes ``seed`` (the layout seed, default 0). The horizon is handled inside the env (no
extra ``TimeLimit`` wrapper), so single and batched envs truncate identically.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from envs.rooms.env import RoomsEnv
from envs.scenarios import get_scenario
from envs.scenarios.ids import NAMESPACE, PANDA_ID, ROOMS_IDS


def make_scenario_env(scenario: str, seed: int | None = None, **kwargs: Any) -> RoomsEnv:
    """Entry point for the rooms ids."""
    extra = {"seed": 0 if seed is None else seed} if scenario == "random100" else {}
    return get_scenario(scenario, **extra).make_env(**kwargs)


def register_all() -> None:
    for env_id, scenario in ROOMS_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point="envs.registration:make_scenario_env",
                kwargs={"scenario": scenario},
                disable_env_checker=False,
            )
    if PANDA_ID not in gym.registry:
        gym.register(PANDA_ID, entry_point="envs.panda.env:PandaWallEnv")


__all__ = ["NAMESPACE", "PANDA_ID", "ROOMS_IDS", "all_ids", "make_scenario_env", "register_all"]


def all_ids() -> list[str]:
    return [*ROOMS_IDS, PANDA_ID]
