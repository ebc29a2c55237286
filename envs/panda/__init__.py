"""Panda reach with an invisible wall (PyBullet)."""

from envs.panda.env import (
    GREEN,
    PANDA_REGIONS,
    PANDA_SPEC,
    RED,
    WALL,
    WORKSPACE,
    PandaWallEnv,
    segment_hits_box,
)

__all__ = [
    "GREEN",
    "PANDA_REGIONS",
    "PANDA_SPEC",
    "RED",
    "WALL",
    "WORKSPACE",
    "PandaWallEnv",
    "segment_hits_box",
]
