"""Continuous n-rooms navigation (DiRL's rooms with configurable doors and traps)."""

from envs.rooms.dynamics import (
    HEADING_SCALE,
    is_free,
    observations,
    proposed_states,
    segment_allowed,
    step_states,
    step_states_blocked,
)
from envs.rooms.env import PointSource, RoomsEnv
from envs.rooms.layout import DEFAULT_DOOR, Door, RoomsLayout, door_key, grid_layout
from envs.rooms.task import (
    BoxReachTask,
    box_sampler,
    choice_sampler,
    dist_to_boxes,
    in_boxes,
)
from envs.rooms.vec_env import RoomsVecEnv
from envs.types import Sampler, TaskFn

__all__ = [
    "DEFAULT_DOOR",
    "HEADING_SCALE",
    "BoxReachTask",
    "Door",
    "PointSource",
    "RoomsEnv",
    "RoomsLayout",
    "RoomsVecEnv",
    "Sampler",
    "TaskFn",
    "box_sampler",
    "choice_sampler",
    "dist_to_boxes",
    "door_key",
    "grid_layout",
    "in_boxes",
    "is_free",
    "observations",
    "proposed_states",
    "segment_allowed",
    "step_states",
    "step_states_blocked",
]
