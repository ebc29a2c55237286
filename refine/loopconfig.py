"""The settings of the refinement loop (:class:`RefineConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from refine.explore import ExploreConfig
from refine.procedures import Params
from spectrl.errors import AutoSpecError


@dataclass(frozen=True)
class RefineConfig:
    threshold: float = 0.99
    params: Params = field(default_factory=Params)
    max_refinements: int = 10
    #: rounds in which every weak edge already tried at its estimate is tried once more (its
    #: candidates trained from new seeds: PPO's outcome on one edge varies with the seed)
    retries: int = 0
    verify_timeout_ms: int = 20_000
    keep_best: bool = True
    #: RouteRefine's exploration for edges no candidate improves (None: off)
    explore: ExploreConfig | None = field(default_factory=ExploreConfig)
    #: an edge whose estimate is below this is given RouteRefine's candidate before the paper's
    #: procedures, and takes it if its route reaches this (0: the paper's order, RouteRefine
    #: only where no procedure reaches ``threshold``; docs/DESIGN.md §7h)
    route_first: float = 0.0
    #: stop once the measured end-to-end success reaches this (0: never; the steps taken do
    #: not depend on it, so a stopped run resumed with a higher bar carries on as one run)
    until: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise AutoSpecError(f"the threshold p must be in (0, 1], got {self.threshold}")
        if self.max_refinements < 0:
            raise AutoSpecError(f"max_refinements must be >= 0, got {self.max_refinements}")
        if self.retries < 0:
            raise AutoSpecError(f"retries must be >= 0, got {self.retries}")
        if not 0.0 <= self.route_first <= 1.0:
            raise AutoSpecError(f"route_first must be in [0, 1], got {self.route_first}")
        if not 0.0 <= self.until <= 1.0:
            raise AutoSpecError(f"until must be in [0, 1] (0: never), got {self.until}")
