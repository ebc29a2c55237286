"""The hand-over state machine of a path policy, written once.

A path ``u0 → u1 → … → uk`` is followed edge by edge: a run on edge ``i`` hands over to edge
``i + 1`` at the first state in ``β(u_{i+1})`` (possibly several edges at one state, the
"completion" reading of :mod:`spectrl.semantics`), fails when a state leaves the current
edge's safe set first, and times out after the edge's horizon. Both the end-to-end evaluation
of a path policy and the environments that replay a prefix path policy use this machine, so
they agree on when an edge is done. A plan that branches (each run takes the edge its state
selects at a vertex, :mod:`refine.learn.plan`) is the same machine with the edges in any order
and a ``successor`` that names each run's next edge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from spectrl.errors import LearnError
from spectrl.regions import Region
from spectrl.types import BoolArray, IntArray


class PathFollower:
    """``n`` runs following the edges ``targets[i]``/``safes[i]``/``horizons[i]``.

    ``segment[j]`` is the edge run ``j`` is on (``k`` once complete), ``seg_steps[j]`` the
    steps it has spent on it; ``alive``/``completed`` say whether it is still following and
    whether it finished the path. ``successor(edges, states)``: the edge each run goes on to
    from the edge it completed (``k``: the run is complete; default the next in order);
    ``start``: the edge each run starts on (default 0).
    """

    def __init__(
        self,
        targets: Sequence[Region],
        safes: Sequence[Region],
        horizons: Sequence[int],
        n: int,
        successor: Callable[[IntArray, NDArray[np.float64]], IntArray] | None = None,
        start: IntArray | None = None,
    ) -> None:
        if not (len(targets) == len(safes) == len(horizons)):
            raise LearnError("a path needs one target, safe set and horizon per edge")
        self.targets = list(targets)
        self.safes = list(safes)
        self.horizons = np.asarray(horizons, dtype=np.int64)
        self.k = len(self.targets)
        self.successor = successor
        self.segment: IntArray = (
            np.zeros(n, dtype=np.int64) if start is None else np.array(start, dtype=np.int64)
        )
        if len(self.segment) != n:
            raise LearnError(f"start names {len(self.segment)} runs' edges; there are {n} runs")
        self.seg_steps: IntArray = np.zeros(n, dtype=np.int64)
        self.alive: BoolArray = np.ones(n, dtype=bool)
        self.completed: BoolArray = np.zeros(n, dtype=bool)
        if self.k == 0:  # the empty path is complete before it starts
            self.alive[:] = False
            self.completed[:] = True

    def groups(self) -> list[tuple[int, IntArray]]:
        """The live runs by the edge they are on: ``(i, runs)`` for each edge some run is on.
        A long path has most of its edges empty at any step: only the occupied ones are
        visited, and each tests only its own runs' states."""
        live = np.flatnonzero(self.alive)
        if live.size == 0:
            return []
        seg = self.segment[live]
        order = np.argsort(seg, kind="stable")
        edges, first = np.unique(seg[order], return_index=True)
        return list(zip(edges.tolist(), np.split(live[order], first[1:]), strict=True))

    def observe(self, states: NDArray[np.float64]) -> BoolArray:
        """Advance on the current states (one row per run): hand over while a state is in the
        current edge's target, then end the runs outside their edge's safe set or past its
        horizon. Returns the runs that ended (completed or failed) at this call."""
        before = self.alive.copy()
        if self.k == 0:
            return np.zeros(len(self.alive), dtype=bool)
        for _ in range(self.k):
            moved = np.zeros(len(self.alive), dtype=bool)
            for i, runs in self.groups():
                moved[runs] = self.targets[i].contains(states[runs])
            if self.successor is None:
                self.segment += moved
            elif moved.any():
                self.segment[moved] = self.successor(self.segment[moved], states[moved])
            self.seg_steps[moved] = 0
            fin = self.alive & (self.segment >= self.k)
            self.completed |= fin
            self.alive &= ~fin
            if not moved.any():
                break
        for i, runs in self.groups():
            self.alive[runs] &= self.safes[i].contains(states[runs])
        self.alive &= ~(self.seg_steps >= self.horizons[np.minimum(self.segment, self.k - 1)])
        ended: BoolArray = before & ~self.alive
        return ended

    def stop(self, runs: BoolArray) -> None:
        """End ``runs`` without completing (e.g. the environment ended their episode)."""
        self.alive &= ~runs

    def tick(self) -> None:
        """One step passed for every live run."""
        self.seg_steps[self.alive] += 1
