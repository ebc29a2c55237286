"""The AutoSpec paper's 9-rooms scenarios, one per refinement procedure.

Rooms are ``(i, j)`` with ``i`` along x and ``j`` along y (room (0, 0) bottom-left). The layouts
are here; the regions and formulas are in ``envs/specs/<name>.toml``. Every scenario has a
``START`` region (a 2x2 square at the start room's centre, the specs' ``initial``) and a
``GOAL``; the layout's default target is the centre of ``GOAL``.
"""

from __future__ import annotations

import itertools

from envs.rooms.layout import Door, RoomsLayout, grid_layout
from envs.scenarios.base import Scenario
from envs.scenarios.specs import Box, boxes_of, packaged_spec


def _box(file: str, region: str) -> Box:
    return boxes_of(packaged_spec(file), region)[0]


def _with_target(layout: RoomsLayout, target: Box) -> RoomsLayout:
    lo, hi = target
    return layout.with_doors(target=((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2))


def _start_at(layout: RoomsLayout, start: Box) -> RoomsLayout:
    lo, hi = start
    return layout.with_doors(start=((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2))


def reach9() -> Scenario:
    """ReachRefine: the goal region spans two rooms, one of which has no door at all."""
    base = grid_layout(
        3, 3, closed=[((2, 1), (2, 2)), ((1, 2), (2, 2))], horizon=150, name="reach9"
    )
    # GOAL = rooms (1,2) and (2,2), the wall between them included
    layout = _start_at(
        _with_target(base, _box("reach9.toml", "GOAL")), _box("reach9.toml", "START")
    )
    return Scenario.from_spec_files(
        "reach9",
        layout,
        {"main": "reach9.toml"},
        failure_mode="half of GOAL (room (2,2)) is sealed and holds GOAL's centre: a policy drawn "
        "towards it is stuck in room (2,1) under the sealed room",
        refinement="ReachRefine: GOAL <- GOAL ∩ hull(reached states) = the room (1,2) part",
        facts={"blocked_room": (2, 2), "reachable_goal_room": (1, 2)},
    )


def avoid9() -> Scenario:
    """AvoidRefine: two routes of two doors from START (0,1) to GOAL (1,2). The right one
    through (1,1) ends in a narrow door flanked by an unsafe region; the upper one through (0,2)
    ends in a wide door. AVOID (in the spec file) is two strips along the top wall of room
    (1,1), leaving a 1-wide lane to the narrow door. The unsafe runs' last 10 states lie right
    of x = 6, so their hull closes the way into (1,1), never START or the upper route."""
    narrow = Door(3.75, 4.25)  # 0.5 wide
    wide = Door(2.5, 5.5)  # 3 wide
    base = grid_layout(
        3,
        3,
        closed=[((0, 0), (0, 1)), ((1, 0), (1, 1)), ((1, 1), (2, 1)), ((1, 2), (2, 2))],
        doors={((1, 1), (1, 2)): narrow, ((0, 2), (1, 2)): wide},
        horizon=150,
        name="avoid9",
    )
    layout = _start_at(
        _with_target(base, _box("avoid9.toml", "GOAL")), _box("avoid9.toml", "START")
    )
    return Scenario.from_spec_files(
        "avoid9",
        layout,
        {"main": "avoid9.toml"},
        failure_mode="the route through room (1,1) squeezes through the narrow door; runs "
        "touch AVOID",
        refinement="AvoidRefine: the safe set !AVOID <- !AVOID minus hull(last states of unsafe "
        "runs), closing room (1,1) so the policy takes the wide door via (0,2)",
        facts={
            "narrow_door": ("y", (1, 1)),
            "wide_door": ("x", (0, 2)),
            "safe_route": [(0, 1), (0, 2), (1, 2)],
        },
    )


def add9() -> Scenario:
    """AddRefine: a staircase of four doors from (0,0) to (2,2)."""
    stairs = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)]
    base = grid_layout(3, 3, edges=list(itertools.pairwise(stairs)), horizon=150, name="add9")
    layout = _with_target(base, _box("add9.toml", "GOAL"))
    return Scenario.from_spec_files(
        "add9",
        layout,
        {"main": "add9.toml"},
        failure_mode="a single edge policy must pass 4 doors in a staircase (~45 steps), "
        "the straight line to GOAL running into walls: too long to learn reliably",
        refinement="AddRefine: waypoint from the midpoints of the successful runs",
        facts={"route": stairs},
    )


def past9() -> Scenario:
    """PastRefine: MID spans rooms (0,1) and (1,1); (1,1) is a one-way trap with no way to
    GOAL, which sits right above the viable room (0,1). START is two boxes, one under the door
    into each MID room, so about half of START -> MID's runs end in the trap whatever the seed
    (from one START box in (0,0) the way into (0,1) was the short one and the trap a small
    share of MID -> GOAL's failures). The doors out of room (0,0) sit at the wall ends nearest
    each other: the right box's way to the viable room, once PastRefine has split MID, turns
    nowhere away from it, and MID -> GOAL's runs enter the viable room right of GOAL's door, so
    a pull up-left leads through it (entering under it, they were led past it: 0.017 on seed
    0). The left box sits at the far left, off the line to the door into (1,0) (beside it, all
    of seed 4's runs went right into the trap and nothing could refine MID -> GOAL)."""
    base = grid_layout(
        3,
        3,
        closed=[((0, 1), (1, 1)), ((1, 1), (2, 1)), ((1, 1), (1, 2))],
        doors={
            ((1, 0), (1, 1)): Door(direction=+1),  # one-way into (1,1)
            ((0, 0), (1, 0)): Door(5.0, 8.0),
            ((0, 0), (0, 1)): Door(5.0, 8.0),
        },
        horizon=150,
        name="past9",
    )
    # the environment's own reset: the left box's centre (the toolkit samples all of START)
    layout = _start_at(_with_target(base, _box("past9.toml", "GOAL")), _box("past9.toml", "START"))
    return Scenario.from_spec_files(
        "past9",
        layout,
        {"main": "past9.toml"},
        failure_mode="runs that reach MID in room (1,1) can never reach GOAL",
        refinement="PastRefine: split MID by a hyperplane (x <= 9) into its viable part",
        facts={"trap_room": (1, 1), "viable_room": (0, 1), "start_rooms": [(0, 0), (1, 0)]},
    )


def or9() -> Scenario:
    """OrRefine: (MID1; GOAL) or (MID2; GOAL) where MID1 -> GOAL has no direct route and START
    -> MID2 has no direct route either: both walls are solid and every way round is a U-turn
    that passes through the other MID room."""
    edges = [
        ((2, 0), (1, 0)),
        ((1, 0), (1, 1)),
        ((1, 1), (2, 1)),
        ((2, 1), (2, 2)),
        ((2, 2), (1, 2)),
        ((0, 0), (1, 0)),
        ((0, 0), (0, 1)),
        ((0, 1), (0, 2)),
    ]
    # doors at the wall ends that the straight lines START -> MID1 and MID2 -> GOAL run into
    doors = {
        ((2, 0), (1, 0)): Door(5.0, 8.0),
        ((1, 0), (1, 1)): Door(5.0, 8.0),
        ((2, 1), (2, 2)): Door(0.0, 3.0),
        ((2, 2), (1, 2)): Door(0.0, 3.0),
    }
    base = grid_layout(3, 3, edges=edges, doors=doors, horizon=150, name="or9")
    layout = _start_at(_with_target(base, _box("or9.toml", "GOAL")), _box("or9.toml", "START"))
    return Scenario.from_spec_files(
        "or9",
        layout,
        {"main": "or9.toml"},
        failure_mode="edge MID1 -> GOAL: GOAL is right above MID1 but the wall is solid, and "
        "distance shaping pulls the agent into it (~0% success); START -> MID2 is "
        "the same kind of U-turn (MID2 right above START, reached only through "
        "MID1), so the coarse spec has no working path at all",
        refinement="OrRefine: add MID1 -> copy(MID2) -> GOAL",
        facts={"mid1_room": (1, 1), "mid2_room": (2, 1), "goal_room": (1, 2), "start_room": (2, 0)},
    )
