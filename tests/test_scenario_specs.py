"""Every scenario's coarse spec file: it is the source of the scenario's regions and formulas,
it loads and compiles, its initial region is where the env starts, and it expresses the
scenario's failure mode. DiRL's spec files agree with the DiRL layouts' room convention."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import envs
from envs.errors import LayoutError
from envs.panda import env as panda
from envs.rooms.analysis import room_distance, room_reachable
from envs.rooms.dynamics import is_free, segment_allowed
from envs.rooms.layout import Room, RoomsLayout, door_key
from envs.scenarios import SPEC_DIR, Scenario, get_scenario, scenario_names, spec_for
from envs.scenarios.hundred import random100_spec_text
from envs.scenarios.specs import complement_union
from spectrl.formula import format_formula
from spectrl.parser import parse_formula
from spectrl.regions import Polytope, Region
from spectrl.specfile import Spec, load_spec

SPEC_FILES = sorted(SPEC_DIR.glob("*.toml"))
ROOMS = [n for n in scenario_names() if n != "random100"]


def scenario(name: str) -> Scenario:
    return get_scenario(name, **({"seed": 0} if name == "random100" else {}))


def has_interior(reg: Region) -> bool:
    return bool(reg.pieces) and float(reg.chebyshev()[1]) > 1e-9


def meets(reg: Region, box: tuple[Sequence[float], Sequence[float]]) -> bool:
    """Whether the region and the box share interior points."""
    return has_interior(reg.intersect(Polytope.box(list(box[0]), list(box[1]))))


# ----------------------------------------------------------------------------- single source
def test_every_scenario_has_a_spec_file() -> None:
    names = {p.name for p in SPEC_FILES}
    for n in (
        "reach9",
        "avoid9",
        "add9",
        "past9",
        "or9",
        "hundred",
        "panda_wall",
        "random100_seed0",
    ):
        assert f"{n}.toml" in names
    for n in ROOMS:
        sc = scenario(n)
        assert sc.spec_path is not None and sc.spec_path.is_file(), n
        assert set(sc.spec_paths) == set(sc.specs)
    assert scenario("random100").spec_path is None


@pytest.mark.parametrize("name", scenario_names())
def test_scenario_regions_and_formulas_are_the_spec_files(name: str) -> None:
    sc = scenario(name)
    file_regions: set[str] = set()
    for key in sc.specs:
        spec = sc.load_spec(key)
        file_regions |= set(spec.regions)
        assert spec.env == sc.env_id and spec.env in envs.all_ids()
        assert spec.initial == sc.start_region == "START"
        assert spec.dim == 2 and spec.coords == ("x", "y")
        # the spec's regions are the scenario's boxes, exactly
        for rname, reg in spec.regions.items():
            assert Region.boxes(sc.region(rname)) == reg, (name, key, rname)
        # the spec's formula prints to text that parses back to it
        assert parse_formula(format_formula(spec.formula), spec.regions) == spec.formula
    # every scenario region is a file region or a derived complement of an avoided one
    derived = {r for r in sc.regions if r not in file_regions}
    assert all(r.startswith("NOT_") and r[4:] in sc.regions for r in derived)


def test_derived_complements() -> None:
    outer = ((0.0, 0.0), (10.0, 10.0))
    holes = [((1.0, 1.0), (3.0, 4.0)), ((2.0, 3.0), (6.0, 5.0))]
    boxes = complement_union(outer, holes)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 10, size=(4000, 2))
    in_hole = np.zeros(len(pts), bool)
    for lo, hi in holes:
        in_hole |= np.all((pts > lo) & (pts < hi), axis=1)
    free = Region.boxes(boxes).contains(pts)
    assert np.array_equal(free, ~in_hole)
    # avoid9's NOT_AVOID: the map minus the two strips
    sc = get_scenario("avoid9")
    spec = sc.load_spec()
    pts = rng.uniform(0, 28, size=(4000, 2))
    not_avoid = Region.boxes(sc.region("NOT_AVOID")).contains(pts)
    avoid_closed = spec.regions["AVOID"].contains(pts)
    assert np.array_equal(not_avoid, ~avoid_closed)  # equal up to the (measure-zero) boundary


def test_random100_is_generated_and_seed0_checked_in() -> None:
    path = SPEC_DIR / "random100_seed0.toml"
    assert path.read_text(encoding="utf-8") == random100_spec_text(0)
    checked_in = load_spec(path)
    gen = spec_for("random100")
    assert gen.regions == checked_in.regions and gen.formula == checked_in.formula
    assert gen.env == checked_in.env == "autospec/RandomHundredRooms-v0"
    other = spec_for("random100", seed=3)
    assert other.regions != checked_in.regions and other.name == "random100_seed3"


def test_spec_for() -> None:
    assert spec_for("reach9") == spec_for("autospec/ReachRefine9-v0")
    assert spec_for("dirl9:spec3") == spec_for("autospec/NineRooms-v0", "spec3")
    assert spec_for("dirl9").name == "dirl-9rooms-spec1"
    path = SPEC_DIR / "or9.toml"
    assert spec_for(str(path)) == spec_for("or9")
    panda_spec = spec_for("autospec/PandaWall-v0")
    assert panda_spec == spec_for("panda_wall") and panda_spec.dim == 3
    blocked = spec_for("dirl16_blocked", "spec2")
    assert blocked.env == "autospec/SixteenRoomsBlocked-v0"
    assert blocked.formula == spec_for("dirl16", "spec2").formula
    with pytest.raises(LayoutError):
        spec_for("nope")
    with pytest.raises(LayoutError):
        spec_for("dirl9", "spec9")


# ----------------------------------------------------------------------------- every file
@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.stem)
def test_spec_file_loads_and_compiles(path: Path) -> None:
    spec = load_spec(path)
    assert spec.initial is not None and spec.env in envs.all_ids()
    assert spec.coords is not None and len(spec.coords) == spec.dim
    graph = spec.compile()
    assert graph.is_acyclic() and graph.source == spec.initial
    for v, reg in graph.vertices.items():
        assert has_interior(reg), (path.stem, v)
    assert load_spec(path) == spec


@pytest.mark.parametrize("name", [*ROOMS, "random100"])
def test_env_starts_in_the_initial_region(name: str) -> None:
    sc = scenario(name)
    init = sc.load_spec().regions["START"]
    assert init.contains(np.asarray([sc.layout.start_point]))[0]
    env = sc.make_env()
    states = []
    for s in range(20):
        env.reset(seed=s)
        states.append(env.state.copy())
    assert init.contains(np.asarray(states)).all()


def test_panda_spec_matches_the_physics() -> None:
    spec = spec_for("panda_wall")
    assert spec.regions["WALL"] == Region.box(*panda.WALL)
    assert spec.regions["WORKSPACE"] == Region.box(*panda.WORKSPACE)
    assert spec.regions["START"].contains(np.asarray([panda.START_POINT]))[0]
    assert panda.PANDA_REGIONS["RED"] == (panda.RED,)
    # failure mode: RED straddles the top of the wall; GREEN is behind it, clear of it
    red, wall, green = spec.regions["RED"], spec.regions["WALL"], spec.regions["GREEN"]
    assert has_interior(red.intersect(wall)) and has_interior(red.difference(wall))
    assert not has_interior(green.intersect(wall))
    assert green.bounding_box()[0][1] > wall.bounding_box()[1][1] > panda.START_POINT[1]
    graph = spec.compile()
    (edge_in,) = [e for e in graph.edges if e[1] == "RED"]
    inside_wall = np.array([[0.5, 0.0, 0.2]])
    assert not graph.edges[edge_in].contains(inside_wall)[0]


# ----------------------------------------------------------------------------- failure modes
def test_reach9_goal_meets_the_sealed_room() -> None:
    sc = get_scenario("reach9")
    goal = sc.load_spec().regions["GOAL"]
    sealed, ok = sc.facts["blocked_room"], sc.facts["reachable_goal_room"]
    assert meets(goal, sc.layout.room_box(sealed)) and meets(goal, sc.layout.room_box(ok))
    start = sc.layout.room_of(sc.layout.start_point)
    assert start is not None
    reach = room_reachable(sc.layout, [start])
    assert sealed not in reach and ok in reach


def test_avoid9_formula_avoids_the_strips_but_leaves_the_lane() -> None:
    sc = get_scenario("avoid9")
    spec = sc.load_spec()
    graph = spec.compile()
    assert list(graph.edges) == [("START", "GOAL")]
    safe = graph.edges[("START", "GOAL")]
    strips = np.array([(np.add(lo, hi) / 2) for lo, hi in sc.region("AVOID")])
    lane = np.array([[14.0, 17.0]])  # between the strips, below the narrow door
    assert not safe.contains(strips).any() and safe.contains(lane).all()
    narrow = sc.layout.door(*sc.facts["narrow_door"])
    assert narrow is not None and narrow.width < sc.layout.max_speed


def test_add9_single_edge_over_four_doors() -> None:
    sc = get_scenario("add9")
    graph = sc.load_spec().compile()
    assert list(graph.edges) == [("START", "GOAL")]
    start, goal = sc.rooms_of("START"), sc.rooms_of("GOAL")
    assert room_distance(sc.layout, start[0], goal[0]) == 4


def test_past9_mid_spans_the_trap() -> None:
    sc = get_scenario("past9")
    spec = sc.load_spec()
    mid = spec.regions["MID"]
    trap, viable = sc.facts["trap_room"], sc.facts["viable_room"]
    assert meets(mid, sc.layout.room_box(trap)) and meets(mid, sc.layout.room_box(viable))
    graph = spec.compile()
    assert set(graph.edges) == {("START", "MID"), ("MID", "GOAL")}
    goal_room = sc.rooms_of("GOAL")[0]
    assert goal_room not in room_reachable(sc.layout, [trap])
    assert goal_room in room_reachable(sc.layout, [viable])


def test_or9_two_goal_vertices_with_the_same_region() -> None:
    sc = get_scenario("or9")
    graph = sc.load_spec().compile()
    goals = sorted(v for v in graph.vertices if v.startswith("GOAL"))
    assert goals == ["GOAL", "GOAL_1"] and graph.finals == frozenset(goals)
    assert graph.vertices["GOAL"] == graph.vertices["GOAL_1"]
    assert set(graph.edges) == {
        ("START", "MID1"),
        ("START", "MID2"),
        ("MID1", "GOAL"),
        ("MID2", "GOAL_1"),
    }
    m1 = sc.facts["mid1_room"]
    assert sc.facts["goal_room"] not in room_reachable(
        sc.layout, [m1], avoid=[sc.facts["mid2_room"]]
    )


def test_hundred_regions_contain_the_traps() -> None:
    sc = get_scenario("hundred")
    spec = sc.load_spec()
    lay = sc.layout
    assert meets(spec.regions["M1"], lay.room_box(sc.facts["sealed_room"]))
    assert meets(spec.regions["M3"], lay.room_box(sc.facts["trap_room"]))
    for k, corner in sc.facts["corners"].items():
        assert Region.box(*lay.block_box(corner, (2, 2))) == spec.regions[k]
    graph = spec.compile()
    assert set(graph.vertices) >= {"M1", "M2", "M3", "M4", "M5", "GOAL"}
    assert ("M1", "M3") in graph.edges and ("M2", "M3") in graph.edges


# ----------------------------------------------------------------------------- DiRL
DIRL = [
    (p, "dirl9" if "9rooms" in p.stem else "dirl16")
    for p in SPEC_FILES
    if p.stem.startswith("dirl_")
]


@pytest.mark.parametrize(("path", "name"), DIRL, ids=lambda x: getattr(x, "stem", x))
def test_dirl_regions_are_room_centres(path: Path, name: str) -> None:
    spec = load_spec(path)
    lay = get_scenario(name).layout
    assert spec.env == get_scenario(name).env_id
    for rname, reg in spec.regions.items():
        lo, hi = (tuple(float(v) for v in x) for x in reg.bounding_box())
        room: Room = (0, 0) if rname == "START" else (int(rname[1]), int(rname[2]))
        assert rname == "START" or rname == f"R{room[0]}{room[1]}"
        assert reg == Region.box(*lay.center_box(room)), rname
        assert lay.room_of(lo) == lay.room_of(hi) == room  # i along x, j along y
        corners = np.array(list(itertools.product((lo[0], hi[0]), (lo[1], hi[1]))))
        assert is_free(lay, corners).all()


def room_route(lay: RoomsLayout, rooms: Sequence[Room], avoid: Sequence[Region] = ()) -> np.ndarray:
    """A legal trajectory through the rooms (room centres and door midpoints, moves <= 0.5);
    a room centre inside an avoided region is replaced by a point 2.5 off it diagonally."""

    def bad(p: np.ndarray) -> bool:
        return any(r.contains(p[None])[0] for r in avoid)

    pts: list[np.ndarray] = [np.asarray(lay.room_center(rooms[0]))]
    for a, b in itertools.pairwise(rooms):
        axis, key, _ = door_key(a, b)
        lo, hi = lay.door_box(axis, key)
        pts.append((np.asarray(lo) + hi) / 2)
        c = np.asarray(lay.room_center(b))
        if bad(c):
            c = next(
                c + d
                for d in 2.5 * np.array([(1, 1), (-1, 1), (1, -1), (-1, -1)])
                if not bad(c + d)
            )
        pts.append(c)
    out = [pts[0]]
    for p, q in itertools.pairwise(pts):
        n = int(np.ceil(np.linalg.norm(q - p) / 0.5))
        out.extend(p + (q - p) * t for t in np.linspace(0, 1, n + 1)[1:])
    traj = np.asarray(out)
    assert segment_allowed(lay, traj[:-1], traj[1:]).all()
    assert not any(r.contains(traj).any() for r in avoid)
    return traj


def bfs_rooms(lay: RoomsLayout, a: Room, b: Room) -> list[Room]:
    prev: dict[Room, Room | None] = {a: None}
    todo = [a]
    while todo:
        u = todo.pop(0)
        for v in lay.neighbors(u):
            if v not in prev:
                prev[v] = u
                todo.append(v)
    assert b in prev
    path = [b]
    while prev[path[-1]] is not None:
        path.append(prev[path[-1]])  # type: ignore[arg-type]
    return path[::-1]


@pytest.mark.parametrize(
    ("name", "key", "waypoints", "avoid"),
    [
        ("dirl9", "spec1", [(0, 0), (2, 0), (0, 0)], ()),
        ("dirl9", "spec3", [(0, 0), (0, 2), (2, 2)], ()),
        ("dirl9", "spec4", [(0, 0), (2, 0)], ("R10",)),
        ("dirl16", "spec2", [(0, 0), (2, 0), (2, 2)], ("R10",)),
    ],
)
def test_dirl_geometric_route_satisfies_the_spec(
    name: str, key: str, waypoints: list[Room], avoid: tuple[str, ...]
) -> None:
    sc = get_scenario(name)
    spec: Spec = sc.load_spec(key)
    rooms: list[Room] = [waypoints[0]]
    for a, b in itertools.pairwise(waypoints):
        rooms += bfs_rooms(sc.layout, a, b)[1:]
    avoided = [spec.regions[r] for r in avoid]
    traj = room_route(sc.layout, rooms, avoided)
    graph = spec.compile()
    assert graph.satisfies(traj)
    # the same route straight through an avoided centre violates the spec
    if avoid:
        assert not graph.satisfies(room_route(sc.layout, rooms))


# ----------------------------------------------------------------------------- pictures
def test_pictures(tmp_path: Path) -> None:
    from envs.pictures import main

    assert main([str(tmp_path), "--only", "or9", "panda_wall", "dirl9"]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {
        "or9.png",
        "or9_graph.png",
        "panda_wall.png",
        "panda_wall_graph.png",
        "dirl9.png",
        "dirl9_spec5_graph.png",
    } <= names
    assert all(1000 < p.stat().st_size < 150_000 for p in tmp_path.iterdir())
