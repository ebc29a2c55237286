"""DiRL's 9-rooms and 16-rooms grids (Jothimurugan et al. 2021, keyshor/dirl) with Specs 1-5.

One convention throughout: room ``(i, j)`` has ``i`` along x and ``j`` along y
(:mod:`envs.rooms.layout`); DiRL's room tuples carry over verbatim (DiRL's first coordinate is
our x). The specs are the files ``envs/specs/dirl_{9,16}rooms_spec{1..5}.toml``: region ``Rij``
is DiRL's 2x2 square at the centre of room ``(i, j)``, ``START`` the one of room (0, 0), and
DiRL's ``alw(avoid_center(r), phi)`` is ``phi avoid Rij``. (DiRL's own ``avoid_center``
computes ``max(low - s, s - high)`` with the wrong grouping and is positive inside the square
too; here the centre really is excluded.) The scenario's regions are the union of the files'
regions plus ``NOT_Rij`` (the map minus the avoided square, as boxes).
"""

from __future__ import annotations

from envs.rooms.layout import grid_layout
from envs.scenarios.base import Scenario

# DiRL rooms_envs.py, grid #3 (env_num 2): the 9-rooms environment of the paper
EDGES_9 = [
    ((0, 0), (0, 1)),
    ((0, 0), (1, 0)),
    ((0, 1), (0, 2)),
    ((1, 0), (1, 1)),
    ((1, 0), (2, 0)),
    ((1, 1), (1, 2)),
    ((2, 0), (2, 1)),
    ((2, 1), (2, 2)),
    ((2, 2), (1, 2)),
]
# DiRL grid #5 (env_num 4): 16 rooms with some doors blocked
BLOCKED_16 = [
    ((0, 1), (1, 1)),
    ((0, 2), (1, 2)),
    ((1, 3), (2, 3)),
    ((1, 1), (2, 1)),
    ((2, 2), (3, 2)),
]

#: spec key -> file (DiRL 9rooms_dirl.py specs 3..7 = the paper's Specs 1..5)
SPEC_FILES_9 = {f"spec{k}": f"dirl_9rooms_spec{k}.toml" for k in range(1, 6)}
#: DiRL 16rooms_dirl.py specs 9..13 = the paper's Specs 1..5; each extends the previous one
SPEC_FILES_16 = {f"spec{k}": f"dirl_16rooms_spec{k}.toml" for k in range(1, 6)}


def dirl9() -> Scenario:
    base = grid_layout(3, 3, edges=EDGES_9, horizon=150, name="dirl9")
    layout = base.with_doors(target=base.room_center((2, 2)))
    return Scenario.from_spec_files(
        "dirl9",
        layout,
        SPEC_FILES_9,
        description="DiRL's 9-rooms environment (grid 3 of rooms_envs.py), horizon 150.",
        failure_mode="none by design (DiRL benchmark)",
        refinement="",
    )


def dirl16(blocked: bool = False) -> Scenario:
    name = "dirl16_blocked" if blocked else "dirl16"
    base = grid_layout(4, 4, closed=BLOCKED_16 if blocked else (), horizon=180, name=name)
    layout = base.with_doors(target=base.room_center((3, 3)))
    return Scenario.from_spec_files(
        name,
        layout,
        SPEC_FILES_16,
        description="DiRL's 16-rooms environment, "
        + ("with DiRL's blocked doors (grid 5)" if blocked else "all doors open (grid 4)")
        + ", horizon 180.",
        failure_mode="none by design (DiRL benchmark)",
        refinement="",
    )
