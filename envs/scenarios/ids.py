"""The Gymnasium ids of the scenarios (namespace ``autospec``); :mod:`envs.registration`
registers them."""

from __future__ import annotations

NAMESPACE = "autospec"

#: gymnasium id -> scenario name
ROOMS_IDS: dict[str, str] = {
    f"{NAMESPACE}/NineRooms-v0": "dirl9",
    f"{NAMESPACE}/SixteenRooms-v0": "dirl16",
    f"{NAMESPACE}/SixteenRoomsBlocked-v0": "dirl16_blocked",
    f"{NAMESPACE}/ReachRefine9-v0": "reach9",
    f"{NAMESPACE}/AvoidRefine9-v0": "avoid9",
    f"{NAMESPACE}/AddRefine9-v0": "add9",
    f"{NAMESPACE}/PastRefine9-v0": "past9",
    f"{NAMESPACE}/OrRefine9-v0": "or9",
    f"{NAMESPACE}/HundredRooms-v0": "hundred",
    f"{NAMESPACE}/RandomHundredRooms-v0": "random100",
}
PANDA_ID = f"{NAMESPACE}/PandaWall-v0"
PANDA_NAMES = ("panda_wall", "panda", PANDA_ID)

#: scenarios generated from a layout seed: a run's ``--seed`` picks the layout
LAYOUT_SEEDED = ("random100",)


def scenario_of(name_or_id: str) -> str:
    """The scenario name behind a scenario name or a registered id."""
    return ROOMS_IDS.get(name_or_id, name_or_id)


def layout_seeded(name_or_id: str) -> bool:
    return scenario_of(name_or_id) in LAYOUT_SEEDED
