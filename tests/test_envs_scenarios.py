"""Each scenario's failure mode is real, decided over the geometry (grid flood fill with the
env's own move check, or BFS over the room graph)."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs.errors import LayoutError
from envs.rooms.analysis import (
    chain_reachable,
    grid_reach,
    room_distance,
    room_reachable,
)
from envs.scenarios import get_scenario, random_hundred, scenario_names
from spectrl.formula import formula_atoms


def centre(box: tuple[tuple[float, ...], tuple[float, ...]]) -> np.ndarray:
    return (np.asarray(box[0]) + np.asarray(box[1])) / 2


def test_registry() -> None:
    assert set(scenario_names()) >= {
        "reach9",
        "avoid9",
        "add9",
        "past9",
        "or9",
        "dirl9",
        "dirl16",
        "hundred",
        "random100",
    }
    with pytest.raises(LayoutError):
        get_scenario("nope")
    with pytest.raises(LayoutError):
        get_scenario("random100")
    for name in scenario_names():
        sc = get_scenario(name, **({"seed": 1} if name == "random100" else {}))
        for boxes in sc.regions.values():
            for lo, hi in boxes:
                assert len(lo) == len(hi) == 2 and all(a <= b for a, b in zip(lo, hi, strict=True))
            # every region referenced by a spec exists
        names = {a.name for spec in sc.specs.values() for a in formula_atoms(spec.formula)}
        assert names <= set(sc.regions), (name, names - set(sc.regions))
        # start states are free
        env = sc.make_env()
        for s in range(5):
            env.reset(seed=s)


def test_reach9_goal_has_unreachable_room() -> None:
    sc = get_scenario("reach9")
    gr = grid_reach(sc.layout, [sc.layout.start_point])
    goal_cells = gr.box_cells(sc.region("GOAL"))
    reached = goal_cells & gr.reached
    assert reached.any()
    blocked_room = sc.layout.room_box(sc.facts["blocked_room"])
    in_blocked = gr.box_cells([blocked_room])
    assert in_blocked.any() and not (in_blocked & gr.reached).any()
    assert (goal_cells & ~gr.reached).sum() >= 0.4 * goal_cells.sum()
    # the coarse goal's centre (the default target) is not even in free space
    assert not gr.reached_at([sc.layout.target_point])[0]


def test_avoid9_narrow_dangerous_door_and_safe_route() -> None:
    sc = get_scenario("avoid9")
    lay = sc.layout
    axis, key = sc.facts["narrow_door"]
    narrow = lay.door(axis, key)
    wide = lay.door(*sc.facts["wide_door"])
    assert narrow is not None and wide is not None
    assert narrow.width < lay.max_speed < wide.width
    start, goal, avoid = lay.start_point, sc.region("GOAL"), sc.region("AVOID")
    # the route through (1,1) uses the narrow door and is no longer than the safe one ...
    assert room_distance(lay, lay.room_of(start), (1, 2)) == 2  # type: ignore[arg-type]
    # ... whose approach lane between the unsafe strips is only 1 wide
    lane = avoid[1][0][0] - avoid[0][1][0]
    assert lane <= 1.0
    # a safe route exists that stays away from AVOID and from the narrow door
    lo, hi = lay.door_box(axis, key)
    dilated = [((a[0] - 1, a[1] - 1), (b[0] + 1, b[1] + 1)) for a, b in avoid]
    gr = grid_reach(lay, [start], forbidden=[*dilated, (lo, hi)])
    assert (gr.box_cells(goal) & gr.reached).any()
    # ... and it keeps 10 (AvoidRefine's k steps of speed <= 1) from AVOID along the way into
    # (1,1), so the hull of the unsafe runs' last 10 states cannot close it: the band x >= 6,
    # from 10 below the strips up to their top, is not needed
    band = [((6.0, a[1] - 10), (b[0] + 10, b[1])) for a, b in avoid]
    gr_far = grid_reach(lay, [start], forbidden=[*band, (lo, hi)])
    assert (gr_far.box_cells(goal) & gr_far.reached).any()
    # without the narrow door the goal room is still 2 doors from START, 3 from room (1,1)
    closed = lay.with_doors(close=[((1, 1), (1, 2))])
    assert room_distance(closed, (0, 1), (1, 2)) == 2
    assert room_distance(closed, (1, 1), (1, 2)) == 3
    assert all(not a[0] <= 4.0 <= b[0] for a, b in avoid)  # START's column is clear
    # through the lane the goal is reachable too (the danger is real, not a wall)
    assert (grid_reach(lay, [start]).box_cells(goal)).any()
    # states inside AVOID are outside NOT_AVOID
    from envs.rooms.task import in_boxes

    pts = np.array([centre(b) for b in avoid])
    assert not in_boxes(pts, list(sc.region("NOT_AVOID"))).any()
    assert in_boxes(np.array([[14.0, 17.0], [4.0, 14.0]]), list(sc.region("NOT_AVOID"))).all()


def test_add9_long_horizon() -> None:
    sc = get_scenario("add9")
    lay = sc.layout
    d = room_distance(lay, (0, 0), (2, 2))
    assert d == 4
    gr = grid_reach(lay, [lay.start_point])
    steps = gr.dist[gr.cells([lay.target_point])][0]
    # each grid step is >= h long: the geodesic is >= 24 units, and the straight line from
    # START to GOAL crosses solid walls (the room (1,1) corners)
    assert steps * gr.h >= 24
    line = np.linspace(lay.start_point, lay.target_point, 200)
    assert not envs.rooms.dynamics.is_free(lay, line).all()
    assert (1, 1) not in lay.neighbors((0, 0)) and (0, 1) not in lay.neighbors((0, 0))


def test_past9_mid_contains_dead_end() -> None:
    sc = get_scenario("past9")
    lay = sc.layout
    fwd = grid_reach(lay, [lay.start_point])
    mid = fwd.box_cells(sc.region("MID"))
    goal_pts = fwd.centers[fwd.box_cells(sc.region("GOAL"))]
    back = grid_reach(lay, goal_pts, backward=True)
    trap = fwd.box_cells([lay.room_box(sc.facts["trap_room"])])
    viable = fwd.box_cells([lay.room_box(sc.facts["viable_room"])])
    assert (mid & trap & fwd.reached).any()  # START reaches the trap part of MID
    assert not (trap & back.reached).any()  # from which GOAL is unreachable
    assert (mid & viable & fwd.reached & back.reached).any()
    # a vertical line separates viable from dead MID states
    xs_ok = fwd.centers[mid & back.reached][:, 0]
    xs_bad = fwd.centers[mid & fwd.reached & ~back.reached][:, 0]
    assert xs_ok.max() < xs_bad.min()
    # GOAL is one door above the viable room: once MID is split, MID* -> GOAL is easy
    assert sc.rooms_of("GOAL")[0] in lay.neighbors(sc.facts["viable_room"])
    # a START box right under each door into MID: the trap is the nearest MID room to one
    left, right = sc.facts["start_rooms"]
    assert sorted(sc.rooms_of("START")) == [left, right]
    assert set(lay.neighbors(left)) >= {sc.facts["viable_room"], right}
    assert sc.facts["trap_room"] in lay.neighbors(right)
    assert right not in lay.neighbors(sc.facts["trap_room"])  # one way


def test_or9_direct_route_blocked() -> None:
    sc = get_scenario("or9")
    lay, f = sc.layout, sc.facts
    m1, m2, g, s = f["mid1_room"], f["mid2_room"], f["goal_room"], f["start_room"]
    assert g not in room_reachable(lay, [m1], avoid=[m2])  # every MID1 -> GOAL route uses MID2
    assert m2 not in room_reachable(lay, [s], avoid=[m1])  # START reaches MID2 only via MID1
    assert room_distance(lay, m1, m2) == 1 and room_distance(lay, m2, g) == 2
    # GOAL is adjacent to MID1 but the wall between them is solid
    assert abs(m1[0] - g[0]) + abs(m1[1] - g[1]) == 1 and g not in lay.neighbors(m1)
    # and so is START -> MID2: MID2 is right above START behind a solid wall, so no coarse
    # path has a direct route and the coarse spec's end-to-end success is ~0
    assert abs(s[0] - m2[0]) + abs(s[1] - m2[1]) == 1 and m2 not in lay.neighbors(s)
    assert lay.room_of(lay.start_point) == s

    def detour(a: str, b: str) -> float:  # the grid geodesic over the straight line
        ca, cb = centre(sc.region(a)[0]), centre(sc.region(b)[0])
        gr = grid_reach(lay, [ca])
        return float(gr.dist[gr.cells([cb])][0] * gr.h / np.linalg.norm(ca - cb))

    assert detour("MID1", "GOAL") >= 1.6 and detour("START", "MID2") >= 1.6  # U-turns
    # the legs of the path OrRefine makes lead through their doors, no detour (with centred
    # doors START -> MID1 and MID2 -> GOAL ended in a corner: 1.10 and 1.03)
    assert max(detour("START", "MID1"), detour("MID1", "MID2"), detour("MID2", "GOAL")) <= 1.0


def test_dirl_avoid_center_is_correct() -> None:
    sc = get_scenario("dirl9")
    from envs.rooms.task import in_boxes

    safe = list(sc.region("NOT_R10"))
    c = np.asarray(sc.layout.room_center((1, 0)))
    inside = c + np.array([[0, 0], [0.5, -0.5], [-0.9, 0.9]])
    outside = np.array([[4.0, 4.0], [c[0] + 1.5, c[1]], [c[0], c[1] - 2.0], [24.0, 24.0]])
    assert not in_boxes(inside, safe).any()
    assert in_boxes(outside, safe).all()
    assert len(sc.specs) == 5 and len(get_scenario("dirl16").specs) == 5


def test_dirl_layouts_match_dirl() -> None:
    d9 = get_scenario("dirl9").layout
    assert len(d9.xdoors) + len(d9.ydoors) == 9
    assert (2, 0) in room_reachable(d9, [(0, 0)]) and (1, 1) not in d9.neighbors((0, 1))
    d16 = get_scenario("dirl16").layout
    assert len(d16.xdoors) + len(d16.ydoors) == 24
    d16b = get_scenario("dirl16_blocked").layout
    assert len(d16b.xdoors) + len(d16b.ydoors) == 19
    assert d9.horizon == 150 and d16.horizon == 180


def test_hundred_failure_modes() -> None:
    sc = get_scenario("hundred")
    lay = sc.layout
    start_room = lay.room_of(lay.start_point)
    reach = room_reachable(lay, [start_room])  # type: ignore[list-item]
    m1 = set(sc.rooms_of("M1"))
    assert sc.facts["sealed_room"] in m1 and sc.facts["sealed_room"] not in reach
    assert m1 - {sc.facts["sealed_room"]} <= reach
    m2, m3 = set(sc.rooms_of("M2")), set(sc.rooms_of("M3"))
    assert not (room_reachable(lay, m1 - {sc.facts["sealed_room"]}, avoid=m2) & m3)
    assert not (room_reachable(lay, [start_room], avoid=m1) & m2)  # type: ignore[list-item]
    onward = set(sc.rooms_of("M4")) | set(sc.rooms_of("M5"))
    trap = sc.facts["trap_room"]
    assert trap in reach and not (room_reachable(lay, [trap]) & onward)
    assert room_reachable(lay, m3 - {trap}) & onward
    stages = [m1 | m2, m3, onward, set(sc.rooms_of("GOAL"))]
    assert chain_reachable(lay, [start_room], stages)[-1]  # type: ignore[list-item]


def test_random_hundred_generator() -> None:
    a, b = random_hundred(5), random_hundred(5)
    assert a.layout.fingerprint() == b.layout.fingerprint() and a.regions == b.regions
    fps = {random_hundred(s).layout.fingerprint() for s in range(6)}
    assert len(fps) == 6
    n_doors, n_possible = 0, 0
    for seed in range(6):
        sc = random_hundred(seed)
        corners = sc.facts["corners"]
        assert set(corners) == {"START", "GOAL", "M1", "M2", "MG", "MG1", "MG2"}
        blocks = [
            {(c[0] + di, c[1] + dj) for di in (0, 1) for dj in (0, 1)} for c in corners.values()
        ]
        assert sum(len(x) for x in blocks) == len(set().union(*blocks)) == 28  # no overlap
        s, g = corners["START"], corners["GOAL"]
        assert {s, g} in ({(0, 8), (8, 0)}, {(8, 8), (0, 0)}) and s[1] == 8
        stages = [
            set(sc.rooms_of("M1")) | set(sc.rooms_of("M2")),
            set(sc.rooms_of("MG")),
            set(sc.rooms_of("MG1")) | set(sc.rooms_of("MG2")),
            set(sc.rooms_of("GOAL")),
        ]
        # solvable from every start room: no run starts where the spec cannot be met
        assert all(chain_reachable(sc.layout, [r], stages)[-1] for r in sc.rooms_of("START"))
        n_doors += len(sc.layout.xdoors) + len(sc.layout.ydoors)
        n_possible += 180
    # conditioning on solvability raises the door density a little above 0.5
    assert 0.4 < n_doors / n_possible < 0.7
    raw = random_hundred(0, require_solvable=False)
    assert raw.facts["door_draws"] == 1


def test_scenario_envs_are_deterministic() -> None:
    sc = envs.get_scenario("hundred")
    e1, e2 = sc.make_env(), sc.make_env()
    o1, _ = e1.reset(seed=9)
    o2, _ = e2.reset(seed=9)
    np.testing.assert_array_equal(o1, o2)
