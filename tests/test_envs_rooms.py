"""Rooms dynamics, layouts and the single env."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import envs
from envs.errors import EnvError, LayoutError
from envs.rooms import (
    BoxReachTask,
    Door,
    RoomsEnv,
    RoomsLayout,
    grid_layout,
    is_free,
    step_states,
    step_states_blocked,
)
from envs.rooms.dynamics import HEADING_SCALE

L9 = grid_layout(3, 3)


def act_towards(dx: float, dy: float) -> np.ndarray:
    """Action moving by (dx, dy) (|d| <= 1) under DiRL's (speed, heading) scaling."""
    v = float(np.hypot(dx, dy))
    th = float(np.arctan2(dy, dx))
    if abs(th) > np.pi / 2:  # go backwards with the opposite heading
        v, th = -v, th - np.sign(th) * np.pi
    return np.array([v, th / HEADING_SCALE])


def move(layout: RoomsLayout, s: tuple[float, float], d: tuple[float, float]) -> np.ndarray:
    return step_states(layout, np.array([s]), act_towards(*d)[None])[0]


def test_errors_are_value_errors() -> None:
    assert issubclass(EnvError, ValueError)
    assert issubclass(LayoutError, EnvError)


def test_action_scaling() -> None:
    s = np.array([[4.0, 4.0]] * 4)
    a = np.array([[1.0, 0.0], [0.5, 1.0], [-1.0, 0.0], [2.0, 0.0]])  # last one clipped
    out = step_states(L9, s, a)
    np.testing.assert_allclose(out, [[5, 4], [4, 4.5], [3, 4], [5, 4]], atol=1e-12)


def test_walls_block_and_doors_pass() -> None:
    # toward the wall at x = 8 outside the door (y = 1): blocked
    np.testing.assert_array_equal(move(L9, (7.5, 1.0), (1.0, 0.0)), [7.5, 1.0])
    # through the door (y in [3, 5]) step by step into room (1, 0)
    s = (7.5, 4.0)
    for _ in range(4):
        s = tuple(move(L9, s, (1.0, 0.0)))
    assert s == pytest.approx((11.5, 4.0))
    # inside the passage, sideways into the wall: blocked
    np.testing.assert_array_equal(move(L9, (9.0, 4.5), (0.0, 0.9)), [9.0, 4.5])
    # diagonal through the door edge: the crossing point y(8) = 5.5 is outside the door
    np.testing.assert_array_equal(move(L9, (7.5, 5.0), (1.0, 1.0)), [7.5, 5.0])
    # map border
    np.testing.assert_array_equal(move(L9, (0.3, 4.0), (-0.5, 0.0)), [0.3, 4.0])
    np.testing.assert_array_equal(move(L9, (27.8, 27.8), (0.5, 0.0)), [27.8, 27.8])


def test_missing_and_one_way_doors() -> None:
    lay = grid_layout(2, 1, doors={((0, 0), (1, 0)): Door(direction=+1)})
    s = (7.5, 4.0)
    for _ in range(4):
        s = tuple(move(lay, s, (1.0, 0.0)))
    assert s[0] > 10  # passed towards increasing x
    np.testing.assert_array_equal(move(lay, (10.5, 4.0), (-1.0, 0.0)), [10.5, 4.0])
    closed = grid_layout(2, 1, closed=[((0, 0), (1, 0))])
    np.testing.assert_array_equal(move(closed, (7.5, 4.0), (1.0, 0.0)), [7.5, 4.0])
    assert lay.neighbors((0, 0)) == [(1, 0)] and lay.neighbors((1, 0)) == []


def test_custom_geometry() -> None:
    lay = grid_layout(2, 2, room_size=5.0, wall=1.5, max_speed=0.5, default_door=Door(1.0, 2.0))
    assert lay.period == 6.5 and lay.extent[1] == (11.5, 11.5)
    s = (4.8, 1.5)
    for _ in range(5):
        s = tuple(step_states(lay, np.array([s]), np.array([[1.0, 0.0]]))[0])
    assert s[0] == pytest.approx(7.3)


def test_bad_input_raises() -> None:
    with pytest.raises(EnvError, match="NaN"):
        step_states(L9, np.array([[np.nan, 1.0]]), np.zeros((1, 2)))
    with pytest.raises(EnvError, match="NaN"):
        step_states(L9, np.array([[1.0, 1.0]]), np.array([[np.nan, 0.0]]))
    with pytest.raises(EnvError, match="free space"):
        step_states(L9, np.array([[9.0, 1.0]]), np.zeros((1, 2)))  # inside a wall
    with pytest.raises(EnvError, match="free space"):
        step_states(L9, np.array([[-1.0, 1.0]]), np.zeros((1, 2)))  # outside the map
    with pytest.raises(EnvError, match="shape"):
        step_states(L9, np.zeros((3,)), np.zeros((1, 2)))
    with pytest.raises(EnvError):
        step_states(L9, np.ones((2, 2)), np.zeros((3, 2)))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"nx": 0, "ny": 3},
        {"nx": 3, "ny": 3, "max_speed": 2.0},
        {"nx": 3, "ny": 3, "room_size": float("nan")},
        {"nx": 3, "ny": 3, "xdoors": {(2, 0): Door()}},  # joins a room outside the grid
        {"nx": 3, "ny": 3, "xdoors": {(0, 0): Door(5.0, 3.0)}},
        {"nx": 3, "ny": 3, "ydoors": {(0, 0): Door(3.0, 9.0)}},
        {"nx": 3, "ny": 3, "xdoors": {(0, 0): Door(direction=2)}},
        {"nx": 3, "ny": 3, "start": (9.0, 9.0)},  # start in a wall corner
        {"nx": 3, "ny": 3, "horizon": 0},
    ],
)
def test_malformed_layouts(kwargs: dict[str, object]) -> None:
    with pytest.raises(LayoutError):
        RoomsLayout(**kwargs)  # type: ignore[arg-type]


def test_non_adjacent_edge_rejected() -> None:
    with pytest.raises(LayoutError):
        grid_layout(3, 3, edges=[((0, 0), (1, 1))])


free_points = st.tuples(st.floats(0, 28), st.floats(0, 28))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(free_points, min_size=1, max_size=30),
    st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=30, max_size=30),
)
def test_moves_stay_free_and_short(
    points: list[tuple[float, float]], actions: list[tuple[float, float]]
) -> None:
    lay = grid_layout(
        3, 3, closed=[((1, 1), (1, 2))], doors={((0, 0), (1, 0)): Door(1.0, 7.5, direction=-1)}
    )
    s = np.array(points)
    s = s[is_free(lay, s)]
    if len(s) == 0:
        return
    for a in actions:
        nxt, blocked = step_states_blocked(lay, s, np.tile(a, (len(s), 1)))
        assert is_free(lay, nxt).all()
        assert np.all(np.hypot(*(nxt - s).T) <= lay.max_speed + 1e-12)
        np.testing.assert_array_equal(nxt[blocked], s[blocked])
        s = nxt


def test_single_env_api() -> None:
    env = RoomsEnv(L9, max_episode_steps=5)
    obs, _ = env.reset(seed=1)
    assert obs.dtype == np.float32 and obs.shape == (4,)
    np.testing.assert_allclose(obs, [4, 4, np.pi / 4, np.hypot(20, 20)], rtol=1e-6)
    obs, _ = env.reset(options={"state": [14.0, 4.0], "target": [4.0, 4.0]})
    np.testing.assert_array_equal(env.unwrapped.state, [14.0, 4.0])
    assert obs[2] == pytest.approx(np.pi) and obs[3] == pytest.approx(10.0)
    for t in range(5):
        obs, r, term, trunc, _ = env.step(np.array([1.0, 0.0], np.float32))
        assert r == 0.0 and not term and trunc == (t == 4)
    with pytest.raises(EnvError):
        env.reset(options={"state": [9.0, 9.0]})
    with pytest.raises(EnvError):
        env.reset(options={"state": [np.nan, 1.0]})
    with pytest.raises(EnvError):
        env.reset(options={"target": [100.0, 1.0]})
    with pytest.raises(EnvError):
        env.reset(options={"bogus": 1})
    with pytest.raises(EnvError):
        env.step(np.array([np.nan, 0.0]))


def test_task_hook() -> None:
    goal = ((5.0, 3.0), (6.0, 5.0))
    task = BoxReachTask(target=[goal], safe=[((0.0, 0.0), (8.0, 8.0))])
    env = RoomsEnv(L9, task=task)
    env.reset(options={"state": [3.0, 4.0]})
    _, r1, term1, _, _ = env.step([1.0, 0.0])
    assert r1 == pytest.approx(1.0) and not term1
    _, r2, term2, _, _ = env.step([1.0, 0.0])
    assert term2 and r2 == pytest.approx(1.0 + task.reach_bonus)
    bad = RoomsEnv(L9, task=lambda p, s: (np.zeros(3), np.zeros(3, bool)))
    bad.reset()
    with pytest.raises(EnvError):
        bad.step([0.0, 0.0])


def test_start_and_target_sources() -> None:
    env = RoomsEnv(
        L9, start=lambda rng, n: np.array([[4.0, 4.0]]) + rng.random((n, 2)), target=(14.0, 14.0)
    )
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    assert 4.0 <= env.state[0] <= 5.0
    np.testing.assert_array_equal(env.target, [14.0, 14.0])
    env.set_start((14.0, 4.0))
    env.reset()
    np.testing.assert_array_equal(env.state, [14.0, 4.0])
    with pytest.raises(EnvError):
        env.set_target(np.zeros(3))


def test_same_seed_same_trajectory() -> None:
    def run(seed: int) -> np.ndarray:
        sc = envs.get_scenario("dirl9")
        env = sc.make_env()
        env.reset(seed=seed)
        env.action_space.seed(seed)
        traj = [env.unwrapped.state.copy()]
        for _ in range(50):
            env.step(env.action_space.sample())
            traj.append(env.unwrapped.state.copy())
        return np.array(traj)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def _kind_by_hand(layout: RoomsLayout, x: float, y: float) -> int:
    """One point's kind (0 wall, 1 room, 2 x-passage, 3 y-passage) from the layout's doors."""
    p, r = layout.period, layout.room_size
    i, j = int(np.floor(x / p)), int(np.floor(y / p))
    if not (0 <= i < layout.nx and 0 <= j < layout.ny):
        return 0
    px, py = x - i * p, y - j * p
    if px <= r and py <= r:
        return 1
    door_x, door_y = layout.xdoors.get((i, j)), layout.ydoors.get((i, j))
    if px > r and py <= r and door_x is not None and door_x.lo <= py <= door_x.hi:
        return 2
    if px <= r and py > r and door_y is not None and door_y.lo <= px <= door_y.hi:
        return 3
    return 0


def test_classify_matches_the_doors_point_by_point() -> None:
    # classify reads only the off-room points' doors; the exact edges of rooms and doors are
    # where a shortcut would go wrong
    from envs.rooms.dynamics import classify
    from envs.scenarios import get_scenario

    layout = get_scenario("random100", seed=7).layout
    rng = np.random.default_rng(0)
    (x0, y0), (x1, y1) = layout.extent
    pts = rng.uniform([x0 - 1, y0 - 1], [x1 + 1, y1 + 1], size=(4000, 2))
    p, r = layout.period, layout.room_size
    pts[:1000, 0] = rng.integers(0, layout.nx, 1000) * p + rng.choice([0.0, r], 1000)
    door_ends = [v for d in layout.xdoors.values() for v in (d.lo, d.hi)]
    pts[1000:2000, 1] = rng.integers(0, layout.ny, 1000) * p + rng.choice(door_ends, 1000)
    kind = classify(layout, pts)[0]
    assert {0, 1, 2, 3} <= set(kind.tolist())
    assert kind.tolist() == [_kind_by_hand(layout, x, y) for x, y in pts.tolist()]
