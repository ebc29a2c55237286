"""The records of a refinement run: every candidate tried (:class:`Attempt`), a trained one
with what training gave (:class:`Trial`) and every accepted step (:class:`AcceptedStep`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from refine.learn import LearnResult
from refine.procedures import Candidate
from spectrl.graph import EdgeKey
from verify.witness import StepReport


@dataclass
class Attempt:
    """One candidate tried on one weak edge (a row of the refinement log and summary.json)."""

    step: int
    edge: EdgeKey
    procedure: str
    description: str
    verified: bool
    accepted: bool = False
    failure: str | None = None
    obligations: int = 0
    verify_seconds: float = 0.0
    p_before: float = 0.0
    p_after: float | None = None
    route: tuple[EdgeKey, ...] = ()
    timesteps: int = 0
    seconds: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "edge": list(self.edge),
            "procedure": self.procedure,
            "description": self.description,
            "verified": self.verified,
            "accepted": self.accepted,
            "failure": self.failure,
            "obligations": self.obligations,
            "verify_seconds": round(self.verify_seconds, 4),
            "success_before": self.p_before,
            "success_after": self.p_after,
            "route": [list(e) for e in self.route],
            "timesteps": self.timesteps,
            "seconds": round(self.seconds, 2),
            "details": self.details,
        }


@dataclass(frozen=True, eq=False)
class Trial:
    """A verified candidate and what training it gave."""

    candidate: Candidate
    report: StepReport
    result: LearnResult
    attempt: Attempt
    #: its learn call's label (the seeds of the edges it trained)
    label: str = ""

    @property
    def p_after(self) -> float:
        return self.attempt.p_after or 0.0


@dataclass(frozen=True)
class AcceptedStep:
    """Step ``index`` of the chain: which procedure refined which edge, and by how much."""

    index: int
    edge: EdgeKey
    procedure: str
    description: str
    success_before: float
    success_after: float

    def info(self) -> dict[str, Any]:
        """The step's record in the certified export."""
        return {
            "procedure": self.procedure,
            "edge": list(self.edge),
            "description": self.description,
            "success_before": self.success_before,
            "success_after": self.success_after,
        }
