"""Gymnasium environments for AutoSpec: continuous n-rooms (single and SB3-batched), the
paper's scenarios, the randomized 100-rooms generator and the Panda arm with an invisible wall.

Importing the package registers the ``autospec/...`` ids (see :mod:`envs.registration`).
"""

from envs.adapters import PandaEdgeEnvFactory, RoomsEdgeEnvFactory, edge_env_factory
from envs.edge import EdgeEnvFactory, FactoryBase, Prefix, PrefixEdge, ReplayEdgeEnvFactory
from envs.errors import EnvError, LayoutError
from envs.gym_replay import GymReplayFactory, GymReplayVecEnv
from envs.registration import PANDA_ID, ROOMS_IDS, all_ids, register_all
from envs.rooms import (
    BoxReachTask,
    Door,
    RoomsEnv,
    RoomsLayout,
    RoomsVecEnv,
    TaskFn,
    grid_layout,
    step_states,
)
from envs.scenarios import Scenario, get_scenario, scenario_names

register_all()

__all__ = [
    "PANDA_ID",
    "ROOMS_IDS",
    "BoxReachTask",
    "Door",
    "EdgeEnvFactory",
    "EnvError",
    "FactoryBase",
    "GymReplayFactory",
    "GymReplayVecEnv",
    "LayoutError",
    "PandaEdgeEnvFactory",
    "Prefix",
    "PrefixEdge",
    "ReplayEdgeEnvFactory",
    "RoomsEdgeEnvFactory",
    "RoomsEnv",
    "RoomsLayout",
    "RoomsVecEnv",
    "Scenario",
    "TaskFn",
    "all_ids",
    "edge_env_factory",
    "get_scenario",
    "grid_layout",
    "register_all",
    "scenario_names",
    "step_states",
]
