"""The compiled wall test (envs.rooms.kernel) gives the vectorised rule's answers, row for row:
on random walks through doors (two-way, one-way, narrow, closed), on points placed on the
faces and door edges themselves, and in its refusal of a state in a wall."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from envs.errors import EnvError
from envs.rooms import Door, RoomsLayout, grid_layout, is_free, kernel
from envs.rooms.dynamics import proposed_states, segment_allowed, vectorised_allowed
from envs.scenarios.hundred import hundred, random_hundred

pytestmark = pytest.mark.skipif(not kernel.COMPILED, reason="numba is not installed")

LAYOUTS = [
    grid_layout(
        3, 3, closed=[((1, 1), (1, 2))], doors={((0, 0), (1, 0)): Door(1.0, 7.5, direction=-1)}
    ),
    grid_layout(2, 3, doors={((0, 1), (0, 2)): Door(3.0, 3.5, direction=1)}),
    grid_layout(3, 2, room_size=5.0, wall=1.5, max_speed=0.5, default_door=Door(1.0, 2.0)),
    hundred().layout,
    random_hundred(4242).layout,  # a generator seed no benchmark uses
]


def both(layout: RoomsLayout, s1: np.ndarray, s2: np.ndarray) -> None:
    want = vectorised_allowed(layout, s1, s2)
    got = segment_allowed(layout, s1, s2)
    assert got.dtype == want.dtype and np.array_equal(got, want)


def walk(layout: RoomsLayout, rng: np.random.Generator, n: int, steps: int) -> int:
    """Random walks from free points; returns how many moves were blocked (so the test sees
    both answers)."""
    hi = (layout.nx * layout.period, layout.ny * layout.period)
    s = rng.uniform((0, 0), hi, (4 * n, 2))
    s = s[is_free(layout, s)][:n]
    blocked = 0
    for _ in range(steps):
        nxt = proposed_states(layout, s, rng.uniform(-1, 1, s.shape))
        both(layout, s, nxt)
        ok = vectorised_allowed(layout, s, nxt)
        blocked += int(np.count_nonzero(~ok))
        s = np.where(ok[:, None], nxt, s)
    return blocked


@pytest.mark.parametrize("layout", LAYOUTS)
def test_random_walks_through_doors_get_the_same_answers(layout: RoomsLayout) -> None:
    assert walk(layout, np.random.default_rng(0), 64, 300) > 0


@settings(max_examples=80, deadline=None)
@given(st.integers(0, len(LAYOUTS) - 1), st.data())
def test_points_on_faces_and_door_edges_get_the_same_answers(
    which: int, data: st.DataObject
) -> None:
    layout = LAYOUTS[which]
    p, r = layout.period, layout.room_size
    # coordinates on a room's faces, a door's edges and just either side of them
    marks = sorted({0.0, r, p, r + 1e-9, r - 1e-9, 1.0, 2.0, 3.0, 3.5, 7.5, 4.0})
    coord = st.builds(
        lambda i, m, e: i * p + m + e,
        st.integers(0, max(layout.nx, layout.ny) - 1),
        st.sampled_from(marks) | st.floats(0, p),
        st.sampled_from([0.0, 1e-12, -1e-12]),
    )
    pts = np.array(data.draw(st.lists(st.tuples(coord, coord), min_size=1, max_size=20)))
    s1 = pts[is_free(layout, pts)]
    if not len(s1):
        return
    d = np.array(
        data.draw(
            st.lists(
                st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=len(s1), max_size=len(s1)
            )
        )
    )
    both(layout, s1, s1 + d * layout.max_speed)


def test_a_state_in_a_wall_is_refused_by_both() -> None:
    layout = LAYOUTS[0]
    s1 = np.array([[4.0, 4.0], [9.0, 9.0]])  # the second lies where four walls meet
    for rule in (segment_allowed, vectorised_allowed):
        with pytest.raises(EnvError, match=r"state \[9.0, 9.0\] is not in the free space"):
            rule(layout, s1, s1)


def test_segments_of_other_shapes_are_refused_before_the_kernel_reads_them() -> None:
    s1 = np.array([[4.0, 4.0], [14.0, 4.0]])
    for s2 in (s1[:1], s1.ravel(), np.zeros((2, 3))):
        with pytest.raises(EnvError, match=r"segments need \(N, 2\) start and end points"):
            segment_allowed(LAYOUTS[0], s1, s2)
    # float32 points are read as float64 by both rules
    both(LAYOUTS[0], s1.astype(np.float32).astype(np.float64), s1 + 0.3)
    assert np.array_equal(
        segment_allowed(LAYOUTS[0], s1.astype(np.float32), s1 + 0.3),
        vectorised_allowed(LAYOUTS[0], s1, s1 + 0.3),
    )


def test_compiles_where_numba_cannot_cache() -> None:
    # numba refuses cache=True when it finds no writable cache directory (a read-only install
    # run by a user with no home; seen as non-root). A function whose source file does not
    # exist takes the same refusal, so the fallback is exercised here as root too.
    ns: dict[str, object] = {}
    exec(compile("def twice(x):\n    return 2.0 * x\n", "<no file>", "exec"), ns)
    compiled = kernel._jit(ns["twice"])  # type: ignore[arg-type]
    assert compiled(1.5) == 3.0
    assert hasattr(compiled, "py_func")  # compiled, not the plain function
