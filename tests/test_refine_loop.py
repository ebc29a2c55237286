"""The verified refinement loop: unsound candidates are never trained or accepted."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

import refine.loop as loop
from refine.loop import RefineConfig, autospec
from refine.procedures import Candidate
from spectrl.graph import AbstractGraph, EdgeKey
from spectrl.regions import Region


@dataclass
class FakeRollouts:
    p_hat: float
    trajectories: tuple[np.ndarray, ...] = ()
    success: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    left_safe: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    reach_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    exit_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


@dataclass
class FakeResult:
    graph: AbstractGraph
    rollouts: dict[EdgeKey, FakeRollouts]
    best_path: tuple[str, ...] | None = None
    policies: dict[EdgeKey, Any] = field(default_factory=dict)
    product: float = 0.0
    product_ci: tuple[float, float] = (0.0, 1.0)
    end_to_end_p: float = 0.0
    end_to_end_ci: tuple[float, float] = (0.0, 1.0)
    total_timesteps: int = 0
    total_seconds: float = 0.0


class FakeLearner:
    """A learner that trains nothing: ``outcome(graph)`` says what learning gave."""

    name = "fake"

    def __init__(self, outcome: Any) -> None:
        self.outcome = outcome

    def learn(self, graph: AbstractGraph, factory: object, **kw: Any) -> Any:
        return self.outcome(graph)


def _graph() -> AbstractGraph:
    V = {"START": Region.box([0, 0], [2, 2]), "GOAL": Region.box([8, 8], [10, 10])}
    return AbstractGraph(2, V, {("START", "GOAL"): Region.universe(2)}, "START", {"GOAL"})


def test_an_unsound_candidate_is_rejected_and_never_trained(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    g = _graph()
    e = ("START", "GOAL")
    calls: list[AbstractGraph] = []

    def fake_learn(graph: AbstractGraph) -> FakeResult:
        calls.append(graph)
        return FakeResult(
            graph, {e: FakeRollouts(0.2 if len(calls) == 1 else 1.0)}, ("START", "GOAL")
        )

    V = dict(g.vertices)
    V["GOAL"] = Region.box([8, 8], [11, 10])  # NOT inside the original goal
    bad = Candidate(
        "reach_refine", e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), "a goal that grew"
    )
    V2 = dict(g.vertices)
    V2["GOAL"] = Region.box([8, 8], [9, 10])
    good = Candidate(
        "reach_refine",
        e,
        g.replace(vertices=V2),
        {v: v for v in V2},
        (e,),
        (e,),
        "a goal that shrank",
    )
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [bad, good])
    logs: list[str] = []
    fake = FakeLearner(fake_learn)
    out = autospec(g, object(), fake, RefineConfig(max_refinements=1), logs.append)  # type: ignore[arg-type]
    first, second = out.attempts
    assert not first.verified and first.failure is not None
    assert (
        "vertex GOAL" in first.failure
        and "is in the first region but not the second" in first.failure
    )
    assert all(c.vertices["GOAL"] != V["GOAL"] for c in calls), "an unverified graph was trained"
    assert second.verified and second.accepted
    assert len(out.chain.steps) == 1 and out.chain.current.vertices["GOAL"] == V2["GOAL"]
    assert any("REJECTED by verification" in line for line in logs)


def test_a_candidate_that_does_not_help_is_not_accepted(monkeypatch: pytest.MonkeyPatch) -> None:
    g = _graph()
    e = ("START", "GOAL")
    fake = FakeLearner(lambda graph: FakeResult(graph, {e: FakeRollouts(0.3)}, ("START", "GOAL")))
    V = dict(g.vertices)
    V["GOAL"] = Region.box([8, 8], [9, 10])
    c = Candidate("reach_refine", e, g.replace(vertices=V), {v: v for v in V}, (e,), (e,), "x")
    monkeypatch.setattr(loop, "candidates", lambda *a, **k: [c])
    out = autospec(g, object(), fake, RefineConfig(), lambda s: None)  # type: ignore[arg-type]
    assert len(out.chain.steps) == 0 and out.attempts[0].verified and not out.attempts[0].accepted


def test_threshold_is_checked() -> None:
    with pytest.raises(Exception, match="threshold"):
        RefineConfig(threshold=1.5)
