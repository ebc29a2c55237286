"""Waypoint placement over explored space (refine.waypoints, refine.funnel): the dense occupancy
grid decides as the cell-by-cell rule does, every hop of a corridor's chain sees its target, the
last hop needs sight only up to the target region, boxes of different sizes give a verified
chain, and a funnel gives starts in two rooms one branch each into one verified chain."""

from __future__ import annotations

import itertools

import numpy as np

from refine.funnel import funnel
from refine.procedures import Candidate
from refine.routing import route_refine, route_refine_boxes
from refine.waypoints import Sight, plan, seen_by, seen_many
from spectrl.graph import AbstractGraph
from spectrl.regions import Region
from verify.witness import verify_step

FINE = np.array([0.25, 0.25])


def _sight(free: list[tuple[float, float, float, float]], fine: np.ndarray = FINE) -> Sight:
    """Explored space: the fine cells whose centres lie in one of the boxes (x0, x1, y0, y1)."""
    cells = set()
    n = int(np.ceil(15.0 / float(np.min(fine))))
    for i, j in itertools.product(range(-4, n), repeat=2):
        x, y = (i + 0.5) * fine[0], (j + 0.5) * fine[1]
        if any(x0 <= x <= x1 and y0 <= y <= y1 for x0, x1, y0, y1 in free):
            cells.add((i, j))
    return Sight(frozenset(cells), np.zeros(2), fine)


# an L-shaped corridor two units wide: along y in [0, 2], then up x in [8, 10]
L = [(0.0, 10.0, 0.0, 2.0), (8.0, 10.0, 0.0, 10.0)]


def test_the_dense_grid_decides_as_the_cell_rule() -> None:
    rng = np.random.default_rng(0)
    cells = {tuple(c) for c in rng.integers(0, 30, size=(500, 2)).tolist()}
    s = Sight(frozenset(cells), np.zeros(2), FINE)
    X = rng.uniform(-1.0, 9.0, size=(3000, 2))
    idx = np.floor(X / FINE).astype(int)
    assert (s.inside(X) == np.array([s._cell(tuple(r)) for r in idx.tolist()])).all()


def test_every_hop_round_a_corner_sees_its_target() -> None:
    s = _sight(L)
    path = np.array(
        [[x, 1.0] for x in np.arange(0.5, 9.0, 0.5)] + [[9.0, y] for y in np.arange(1.5, 9.6, 0.5)]
    )
    starts = np.array([[0.5, 0.5], [0.5, 1.5], [1.5, 1.0]])
    hops = plan(s, path, 32, np.array([0.5, 0.5]), starts)
    assert len(hops) >= 1 and min(hops.seen) == 1.0
    # the corner cannot be cut: no straight line from the start column to the top of the L
    assert seen_by(s, starts, path[-1]) == 0
    for a, b in itertools.pairwise([*hops.points, path[-1]]):
        assert seen_by(s, a[None], b) == 1


def test_the_last_hop_needs_sight_only_up_to_the_target() -> None:
    # the target (x >= 6) is explored along the one run that entered it only: without the goal
    # the last hop threads the one explored strip, with it the target is open
    s = _sight([(0.0, 6.0, 0.0, 4.0), (6.0, 9.25, 1.75, 2.25)])
    path = np.array([[x, 2.0] for x in [*np.arange(0.5, 6.0, 0.5), 6.5, 7.5, 8.5, 9.0]])
    starts = np.array([[0.5, 0.3], [0.5, 3.7]])
    blind = plan(s, path, 32, np.array([0.5, 0.5]), starts)
    seen = plan(s, path, 32, np.array([0.5, 0.5]), starts, lambda X: X[:, 0] >= 6.0)
    assert min(seen.seen) == 1.0 and min(seen.roomy) == 1.0
    assert blind.roomy[-1] < 1.0


def test_boxes_of_their_own_sizes_give_a_verified_chain() -> None:
    g = AbstractGraph(
        2,
        {"A": Region.box([0, 0], [2, 2]), "B": Region.box([8, 8], [10, 10])},
        {("A", "B"): Region.box([0, 0], [10, 10])},
        "A",
        frozenset({"B"}),
    )
    pts = np.array([[5.0, 1.0], [9.0, 5.0]])
    halves = np.array([[1.0, 1.0], [0.5, 0.5]])
    cand = route_refine(g, ("A", "B"), pts, halves)
    assert isinstance(cand, Candidate)
    w1, w2 = (w for w in cand.graph.vertices if w not in g.vertices)
    assert cand.graph.vertices[w2].contains(np.array([[9.4, 5.4]]))[0]
    assert not cand.graph.vertices[w2].contains(np.array([[9.7, 5.0]]))[0]
    assert cand.graph.vertices[w1].contains(np.array([[5.9, 1.9]]))[0]
    report = verify_step(g, cand.graph, cand.witness)
    assert report.ok, report.failure


def test_a_funnel_gives_each_room_of_starts_its_own_branch_into_one_chain() -> None:
    # room A [0, 4] x [0, 4] joins room B [6, 10] x [0, 4] by a passage at y in [1.5, 2.5];
    # the way out goes up from B through [8, 9] x [4, 12]
    s = _sight(
        [(0.0, 4.0, 0.0, 4.0), (4.0, 6.0, 1.5, 2.5), (6.0, 10.0, 0.0, 4.0), (8.0, 9.0, 4.0, 12.0)]
    )
    up = [np.array([8.5, y]) for y in np.arange(4.5, 12.0, 0.5)]
    via = [np.array([x, 2.0]) for x in np.arange(3.5, 8.6, 0.5)] + [np.array([8.5, 3.0])]
    from_a = [
        np.array([np.array([0.5, 3.5]), *via, *up]),
        np.array([np.array([0.5, 0.5]), *via, *up]),
    ]
    from_b = [np.array([np.array([9.5, 0.5]), np.array([8.5, 3.0]), *up])]
    main = from_a[0]
    out = funnel(s, main, [*from_a, *from_b], 32, np.array([0.5, 0.5]), None)
    assert out is not None and out.branches >= 2 and out.covered == 1.0
    assert len(out.boxes[0]) >= 2  # the first waypoint is a union: one box in sight of each room
    meet = out.boxes[out.depth - 1]
    has = [any(np.array_equal(meet[0][0], c) for c, _ in b) for b in out.boxes[: out.depth]]
    # a branch that has reached the meeting box stays in it: once a piece, always a piece
    assert len(meet) == 1 and has[-1] and has == sorted(has)
    for w in (*from_a, *from_b):  # every start sees some box of the first waypoint with room
        first = out.boxes[0]
        _, spare = seen_many(
            s, w[:1], np.array([c for c, _ in first]), np.array([h for _, h in first])
        )
        assert spare.max() == 1
    g = AbstractGraph(
        2,
        {"A": Region.box([0, 0], [10, 4]), "B": Region.box([8, 11], [9, 12])},
        {("A", "B"): Region.box([0, 0], [10, 12])},
        "A",
        frozenset({"B"}),
    )
    cand = route_refine_boxes(g, ("A", "B"), out.boxes)
    assert isinstance(cand, Candidate) and "unions of boxes" in cand.description
    report = verify_step(g, cand.graph, cand.witness)
    assert report.ok, report.failure


def _seen_reference(
    s: Sight, sources: np.ndarray, targets: np.ndarray, box: np.ndarray, goal: object
) -> tuple[np.ndarray, np.ndarray]:
    """``seen_many`` line by line, as its docstring says."""
    from refine.waypoints import CLEAR

    seen, spare = np.zeros(len(targets), int), np.zeros(len(targets), int)
    for (j, b), a in itertools.product(enumerate(targets), sources):
        n = int(np.ceil(np.linalg.norm(b - a) / s.step)) + 1
        pts = a + (np.arange(n) / max(n - 1, 1))[:, None] * (b - a)
        if np.isnan(box[j, 0]):
            done = np.asarray(goal(pts), bool)  # type: ignore[operator]
        else:
            done = np.all(np.abs(pts - b) <= box[j], axis=1)
        near = np.linalg.norm((pts - a) / s.fine, axis=1) < CLEAR
        ok = bool((done | s.inside(pts)).all())
        seen[j] += ok
        spare[j] += ok and bool((done | near | (s.clearance(pts) >= CLEAR)).all())
    return seen, spare


def test_lines_are_seen_as_the_line_by_line_rule_says() -> None:
    from refine.waypoints import seen_boxes

    for k in range(16):
        rng = np.random.default_rng(k)
        # cells of one size, and (as an archive over a non-square state box has) of two
        fine = FINE if k % 2 == 0 else np.array([0.25, 0.4])
        s = _sight(
            [
                tuple(sorted(rng.uniform(0, 12, 2))) + tuple(sorted(rng.uniform(0, 12, 2)))
                for _ in range(4)
            ],  # type: ignore[misc]
            fine,
        )
        sources, targets = rng.uniform(-1, 13, (12, 2)), rng.uniform(-1, 13, (7, 2))
        # one box for every target (as plan asks) and one of each target's own
        boxes = [np.full((7, 2), z) for z in (0.5, 1.5)] + [rng.uniform(0.2, 1.5, (7, 2))]
        for b in boxes:
            b[-1] = np.nan  # the last target's runs end in the goal region

        def goal(X: np.ndarray) -> np.ndarray:
            return np.asarray(X[:, 0] > 11.0)

        got = seen_boxes(s, sources, targets, list(boxes), goal)
        for b, (seen, spare) in zip(boxes, got, strict=True):
            want = _seen_reference(s, sources, targets, b, goal)
            assert (seen == want[0]).all() and (spare == want[1]).all()
            alone = seen_many(s, sources, targets, b, goal)
            assert (alone[0] == seen).all() and (alone[1] == spare).all()
        assert s.clearance(np.array([[-50.0, -50.0]]))[0] == 0.0  # off the grid: unexplored
