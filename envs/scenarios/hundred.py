"""100-rooms scenarios: the hand-made one of the paper's DiRL-vs-LSTS experiment and the
randomized generator of its appendix. Regions are 2x2 blocks of rooms.

The hand-made scenario's regions and formula are in ``envs/specs/hundred.toml``. The randomized
one depends on its seed, so its spec is generated (:func:`random100_spec`, or ``python -m
envs.scenarios random100 SEED [OUT.toml]``); ``envs/specs/random100_seed0.toml`` is seed 0, the
default of ``autospec/RandomHundredRooms-v0``.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from envs.errors import LayoutError
from envs.rooms.analysis import chain_reachable
from envs.rooms.layout import Door, Room, RoomsLayout, door_key, grid_layout
from envs.scenarios.base import Box, Scenario, box
from envs.scenarios.ids import ROOMS_IDS
from envs.scenarios.specs import boxes_of, packaged_spec, spec_from_boxes, spec_toml
from spectrl.specfile import Spec

RANDOM_ID = next(i for i, n in ROOMS_IDS.items() if n == "random100")
RANDOM_SPEC = (
    "achieve START; (achieve M1 or achieve M2); achieve MG; "
    "(achieve MG1 or achieve MG2); achieve GOAL"
)


def _block_rooms(corner: Room) -> list[Room]:
    i, j = corner
    return [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]


def _block(layout: RoomsLayout, corner: Room) -> Box:
    lo, hi = layout.block_box(corner, (2, 2))
    return box(lo, hi)


def _seal(room: Room, n: int) -> list[tuple[Room, Room]]:
    i, j = room
    out = []
    for nb in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
        if 0 <= nb[0] < n and 0 <= nb[1] < n:
            out.append((room, nb))
    return out


def hundred() -> Scenario:
    """The hand-made 100-rooms layout.

    Three bands of rows (0-3, 4-6, 7-9) separated by solid walls with one gap each: (9,3)-(9,4)
    and (3,6)-(3,7). In the bottom band a solid wall between columns 6 and 7 has one door, from
    M1's room (6,1) into M2's room (7,1). Regions (hundred.toml; lower-left rooms of 2x2
    blocks): START (0,0), M1 (5,1), M2 (7,1), M3 (4,4), M4 (1,7), M5 (5,7), GOAL (8,8).
    Traps: M1's room (5,2) is sealed (ReachRefine); M3's room (5,5) is entered one-way from
    (5,4) and has no exit (PastRefine); every way from M1 to M3 passes through M2 (OrRefine
    adds M1 -> copy(M2) -> M3).
    """
    n = 10
    closed: list[tuple[Room, Room]] = []
    closed += [((i, 3), (i, 4)) for i in range(n) if i != 9]
    closed += [((i, 6), (i, 7)) for i in range(n) if i != 3]
    closed += [((6, j), (7, j)) for j in range(4) if j != 1]
    closed += _seal((5, 2), n)
    closed += _seal((5, 5), n)
    doors = {((5, 4), (5, 5)): Door(direction=+1)}
    base = grid_layout(n, n, closed=closed, doors=doors, horizon=1000, name="hundred")
    layout = base.with_doors(target=base.room_center((9, 9)))
    spec = packaged_spec("hundred.toml")
    # the lower-left room of each 2x2 block region
    corners = {
        k: layout.room_of((lo[0], lo[1]))
        for k in spec.regions
        for ((lo, _),) in [boxes_of(spec, k)]
    }
    return Scenario.from_spec_files(
        "hundred",
        layout,
        {"main": "hundred.toml"},
        failure_mode="M1 contains a sealed room; M1 -> M3 must pass through M2; part of M3 "
        "(room (5,5)) cannot reach M4 or M5",
        refinement="ReachRefine on START -> M1, OrRefine on M1 -> M3 (via M2), PastRefine on "
        "M3 -> M4/M5",
        facts={"sealed_room": (5, 2), "trap_room": (5, 5), "corners": corners},
    )


def _rooms_of(corners: Iterable[Room]) -> list[Room]:
    out: list[Room] = []
    for c in corners:
        out.extend(_block_rooms(c))
    return out


def _place_blocks(rng: np.random.Generator, n: int) -> dict[str, Room]:
    """START and GOAL in opposite corners, then M1, M2, MG, MG1, MG2 without overlap."""
    top, right = n - 2, n - 2
    pairs = [((0, top), (right, 0)), ((right, top), (0, 0))]  # (TL, BR), (TR, BL)
    start_c, goal_c = pairs[int(rng.integers(2))]
    corners: dict[str, Room] = {"START": start_c, "GOAL": goal_c}
    occupied = set(_rooms_of([start_c, goal_c]))
    for name in ("M1", "M2", "MG", "MG1", "MG2"):
        valid = [
            (i, j)
            for i in range(n - 1)
            for j in range(n - 1)
            if not occupied.intersection(_block_rooms((i, j)))
        ]
        if not valid:
            raise LayoutError("no room left to place region " + name)
        c = valid[int(rng.integers(len(valid)))]
        corners[name] = c
        occupied.update(_block_rooms(c))
    return corners


def _adjacent_pairs(n: int) -> list[tuple[Room, Room]]:
    adj: list[tuple[Room, Room]] = []
    for i in range(n):
        for j in range(n):
            if i + 1 < n:
                adj.append(((i, j), (i + 1, j)))
            if j + 1 < n:
                adj.append(((i, j), (i, j + 1)))
    return adj


def random_hundred(
    seed: int,
    *,
    n: int = 10,
    p_door: float = 0.5,
    require_solvable: bool = True,
    max_tries: int = 10_000,
) -> Scenario:
    """The paper's randomized 100-rooms layout for one seed (deterministic).

    Start and Goal are 2x2 blocks in opposite corners (the pair (TL, BR) or (TR, BL) drawn
    uniformly; Start at the top); M1, M2, MG, MG1, MG2 are 2x2 blocks drawn uniformly from the
    positions not overlapping earlier ones; each door between adjacent rooms is present with
    probability ``p_door``. With ``require_solvable`` the door draw is repeated (same
    generator) until the spec has a route over the room graph from every room of Start (the
    runs start anywhere in Start, so a sealed start room would cap every method's success);
    ``facts["door_draws"]`` says how many draws were needed.
    """
    if not isinstance(seed, int | np.integer):
        raise LayoutError(f"seed must be an integer, got {seed!r}")
    if n < 4 or not 0.0 <= p_door <= 1.0:
        raise LayoutError("need n >= 4 and 0 <= p_door <= 1")
    rng = np.random.default_rng(int(seed))
    corners = _place_blocks(rng, n)
    start_c, goal_c = corners["START"], corners["GOAL"]
    adj = _adjacent_pairs(n)
    start_room = start_c
    stages = [
        _rooms_of([corners["M1"], corners["M2"]]),
        _rooms_of([corners["MG"]]),
        _rooms_of([corners["MG1"], corners["MG2"]]),
        _rooms_of([corners["GOAL"]]),
    ]
    layout: RoomsLayout | None = None
    draws = 0
    for draws in range(1, max_tries + 1):  # noqa: B007 - the count is reported
        present = rng.random(len(adj)) < p_door
        edges = [e for e, keep in zip(adj, present, strict=True) if keep]
        cand = grid_layout(n, n, edges=edges, horizon=1000, name=f"random100_seed{seed}")
        if not require_solvable or all(
            chain_reachable(cand, [r], stages)[-1] for r in _block_rooms(start_c)
        ):
            layout = cand
            break
    if layout is None:
        raise LayoutError(f"no solvable door draw in {max_tries} tries (seed {seed})")
    layout = layout.with_doors(
        start=layout.room_center(start_room), target=layout.room_center(goal_c)
    )
    regions = {k: (_block(layout, c),) for k, c in corners.items()}
    name = f"random100_seed{seed}"
    description = f"randomized 100-rooms layout, seed {seed}"
    spec = spec_from_boxes(
        name,
        regions,
        RANDOM_SPEC,
        env=RANDOM_ID,
        initial="START",
        description=description,
        coords=("x", "y"),
    )
    return Scenario(
        name,
        layout,
        {"main": spec},
        description=description,
        failure_mode="random walls make some edges (typically MG -> MG1/MG2) long or blocked",
        refinement="AddRefine / ReachRefine on bottleneck edges, OrRefine / branch switching",
        facts={
            "corners": corners,
            "door_draws": draws,
            "seed": int(seed),
            "doors": sorted(
                door_key(a, b)[:2] for a, b in adj if layout.door(*door_key(a, b)[:2]) is not None
            ),
        },
    )


def random100_spec(seed: int, **kwargs: object) -> Spec:
    """The coarse spec of ``random_hundred(seed, **kwargs)`` (generated from its regions)."""
    return random_hundred(seed, **kwargs).spec  # type: ignore[arg-type]


def random100_spec_text(seed: int) -> str:
    """Spec-file text (with a comment header) of ``random_hundred(seed)``; the checked-in
    ``envs/specs/random100_seed0.toml`` is ``random100_spec_text(0)``."""
    sc = random_hundred(seed)
    header = [
        f"AutoSpec scenario 'random100', seed {seed}: GENERATED by",
        f"  python -m envs.scenarios random100 {seed} OUT.toml  (do not edit; regenerate).",
        "Rooms (i, j): i along x, j along y, room (0, 0) bottom-left; room (i, j) spans",
        "  [10i, 10i+8] x [10j, 10j+8]. Regions are 2x2 blocks of rooms; each door between",
        "  adjacent rooms is present with probability 0.5 (redrawn until the spec has a route",
        "  from every room of Start).",
        "The env samples start states uniformly from the free part of START.",
        f"Failure mode: {sc.failure_mode}.",
        f"Expected refinement: {sc.refinement}.",
    ]
    used = {k: v for k, v in sc.regions.items() if not k.startswith("NOT_")}
    return spec_toml(
        sc.name,
        used,
        RANDOM_SPEC,
        env=sc.env_id,
        initial=sc.start_region,
        description=sc.description,
        coords=("x", "y"),
        header=header,
    )
