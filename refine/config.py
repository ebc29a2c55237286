"""The options of one AutoSpec run, in one serialisable record.

:class:`RunConfig` is what ``python -m refine run`` parses, what the Python API takes, what the
run directory and the certified export record, and what a resumed run restores: one set of
defaults for the CLI and the library.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the CLI builds its options from this module: --verify runs without numpy
    from refine.learn import LearnConfig
    from refine.loop import RefineConfig

#: what ``python -m refine`` runs with no command
DEFAULT_SCENARIO = "reach9"
#: options a resumed run may change (the numbers of the steps already taken do not depend on
#: them); every other option is the run's own and a different value is refused
RESUMABLE = ("max_refinements", "until", "threads", "workers", "backend", "address")
LEARNERS = ("dirl", "lsts")
#: where independent jobs run (refine.parallel)
BACKENDS = ("process", "ray")
#: options that say where a run's jobs ran, not what it computed (the export leaves them out)
PLACEMENT = ("workers", "backend", "address")
#: options added after runs were recorded without them, and the value that reproduces those
#: runs (a run directory or export that lacks one ran as if it had this)
LEGACY = {
    "hop_horizon": 0.0,
    "hop_stop": 0.0,
    "retries": 0,
    "warm_start": False,
    "hop_keep": 0.0,
    "route_first": 0.0,
    "until": 0.0,
}


#: the options of the large worlds (random100's plans of 67-95 edges, hundred's of 45): the
#: paper's 80k timesteps per edge and 1000 rollouts, RouteRefine's chains per group of start
#: states, random actions for stuck runs, 20 steps; a worker per core, which changes no number
#: (random100 layout 3, four steps: 1,114.5 s serial, 986.1 s on 2 workers, the same results)
LARGE: dict[str, Any] = {
    "timesteps": 80_000,
    "n_eval": 1000,
    "confirm": 1000,
    "branches": 4,
    "unstick": 5,
    "unstick_steps": 5,
    "max_refinements": 20,
    "workers": 0,
}
#: per scenario, the options its results in the README were measured with. The CLI starts a
#: run of the scenario from them (an option given on the command line wins); the defaults
#: of :class:`RunConfig` are for the small worlds, where a run takes minutes
RECOMMENDED: dict[str, dict[str, Any]] = {"random100": LARGE, "hundred": LARGE}


def recommended(target: str | None) -> dict[str, Any]:
    """The options :data:`RECOMMENDED` gives a scenario name (none for anything else)."""
    return dict(RECOMMENDED.get(target or DEFAULT_SCENARIO, {}))


def is_spec_file(target: str) -> bool:
    """Whether ``target`` names a spec file rather than a scenario or env id (as
    :func:`refine.app.resolve` reads it)."""
    return target.endswith(".toml") or Path(target).exists()


def recorded_target(target: str) -> str:
    """How a run records its target: a spec file by its absolute path, so that ``--resume``
    works from any directory; a scenario name or env id as it is."""
    return str(Path(target).resolve()) if is_spec_file(target) else target


def shown_target(target: str) -> str:
    """A recorded target as a log shows it: a spec file under this directory relative to it
    (the absolute record is for ``--resume``; a log read elsewhere should not carry it)."""
    if not is_spec_file(target):
        return target
    path = Path(target)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def default_out(target: str, seed: int) -> Path:
    """``runs/<name>-seed<seed>``: a spec file's stem, or the scenario name or env id (with
    ``/`` replaced), as :func:`refine.app.resolve` names the target."""
    name = Path(target).stem if is_spec_file(target) else target.replace("/", "_")
    return Path("runs") / f"{name}-seed{seed}"


def flag(name: str) -> str:
    """A :class:`RunConfig` field's command-line flag, without its dashes."""
    return name.replace("_", "-")


PPO_CONFIGS = ("fast", "paper")
NONNEGATIVE = (
    "patience",
    "avoid_k",
    "max_refinements",
    "edge_horizon",
    "hop_horizon",
    "restarts",
    "retries",
    "confirm",
    "unstick",
    "workers",
    "seed",
)
SHAPINGS = ("center", "region")


def _error(message: str) -> Exception:
    from spectrl.errors import AutoSpecError

    return AutoSpecError(message)


def _opt(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RunConfig:
    """Every option of a run (``python -m refine run --help`` shows the same text)."""

    learner: str = _opt("dirl", "the learner: dirl or lsts")
    threshold: float = _opt(0.99, "success probability an edge must reach (paper: 0.99)")
    timesteps: int = _opt(40_000, "most PPO timesteps per edge")
    n_eval: int = _opt(300, "rollouts per edge estimate and end-to-end evaluation (paper: 1000)")
    ppo: str = _opt("fast", "PPO configuration: 'fast' (batched) or 'paper'")
    max_refinements: int = _opt(5, "most refinement steps to accept")
    until: float = _opt(0.0, "stop once the measured end-to-end success reaches this (0: never)")
    shaping: str = _opt("center", "edge reward: progress to the target's centre, or to the region")
    deterministic: bool = _opt(False, "evaluate with deterministic actions (off: sampled)")
    unstick: int = _opt(0, "random actions once a run's state stays this many steps (0: off)")
    unstick_steps: int = _opt(4, "how many random actions --unstick takes")
    patience: int = _opt(0, "stop an edge after this many checks without improvement (0: never)")
    restarts: int = _opt(0, "retrain an edge short of --stop-at from new seeds")
    retries: int = _opt(
        1, "once every weak edge was tried, try the best path's again (new seeds), N times"
    )
    stop_at: float = _opt(0.99, "a DiRL edge stops training once its check estimate reaches this")
    confirm: int = _opt(300, "DiRL: rollouts that must confirm a check at --stop-at (0: none)")
    branches: int = _opt(1, "RouteRefine: up to this many chains, one per group of start states")
    hop_horizon: float = _opt(
        10.0, "RouteRefine: a hop's steps, in straight-run steps across its boxes (0: no cap)"
    )
    hop_stop: float = _opt(
        0.998, "RouteRefine: a hop stops training once its check reaches this (0: --stop-at)"
    )
    hop_keep: float = _opt(
        0.0,
        "RouteRefine: past half its budget, a hop confirmed at this stops, and a warm start "
        "confirmed at it is not retrained (0: off)",
    )
    warm_start: bool = _opt(
        True, "RouteRefine: a hop starts from the previous hop's policy where that one reaches it"
    )
    route_first: float = _opt(
        0.0,
        "RouteRefine: an edge below this is given a route before the paper's procedures, "
        "and takes it if its route reaches this (0: the paper's order)",
    )
    avoid_k: int = _opt(10, "AvoidRefine's tail length k")
    margin: float = _opt(0.5, "grow each hull by this much (sound: intersected with the original)")
    seed: int = _opt(0, "makes the run reproducible")
    layout: int = _opt(-1, "layout of scenarios generated per seed, e.g. random100 (-1: --seed)")
    edge_horizon: int = _opt(0, "most steps per edge (0: the environment's horizon)")
    threads: int = _opt(1, "torch threads (1 is fastest for small MLPs on few cores)")
    workers: int = _opt(1, "jobs at once, one worker each (1: in this process; 0: one per core)")
    backend: str = _opt("process", "where workers run: process (this machine) or ray")
    address: str = _opt("", "Ray cluster to join, e.g. ray://head:10001 ('': start a local Ray)")

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise _error(f"unknown learner {self.learner!r}; known: {list(LEARNERS)}")
        if self.shaping not in SHAPINGS:
            raise _error(f"unknown shaping {self.shaping!r}; known: {list(SHAPINGS)}")
        for key in ("timesteps", "n_eval", "threads", "unstick_steps", "branches"):
            if getattr(self, key) < 1:
                raise _error(f"{key} must be >= 1, got {getattr(self, key)}")
        for key in NONNEGATIVE:
            if not getattr(self, key) >= 0:  # also NaN
                raise _error(f"{key} must be >= 0, got {getattr(self, key)}")
        if self.layout < -1:
            raise _error(f"layout must be >= 0 (or -1: the seed's), got {self.layout}")
        if not 0.0 <= self.margin < 1e6:  # the hull's growth is rounded to short rationals
            raise _error(f"margin must be a number from 0 to 1e6, got {self.margin}")
        if self.backend not in BACKENDS:
            raise _error(f"unknown back end {self.backend!r}; known: {list(BACKENDS)}")
        if self.address and self.backend != "ray":
            raise _error(f"address {self.address!r} needs backend 'ray'")
        if self.ppo not in PPO_CONFIGS:
            raise _error(f"unknown PPO configuration {self.ppo!r}; known: {PPO_CONFIGS}")
        for key in ("threshold", "stop_at"):
            if not 0.0 < getattr(self, key) <= 1.0:
                raise _error(f"{key} must be in (0, 1], got {getattr(self, key)}")
        if not 0.0 <= self.hop_stop <= 1.0:
            raise _error(f"hop_stop must be in (0, 1] or 0 (off), got {self.hop_stop}")
        if not 0.0 <= self.route_first <= 1.0:
            raise _error(f"route_first must be in [0, 1] (0: off), got {self.route_first}")
        if not 0.0 <= self.until <= 1.0:
            raise _error(f"until must be in [0, 1] (0: never), got {self.until}")
        if not 0.0 <= self.hop_keep <= 1.0:
            raise _error(f"hop_keep must be in (0, 1] or 0 (off), got {self.hop_keep}")
        stop = self.hop_stop or self.stop_at
        if self.hop_keep and (self.hop_keep >= stop or not self.confirm):
            raise _error(
                f"hop_keep {self.hop_keep} does nothing with a hop stop of {stop} and "
                f"confirm {self.confirm}: it needs confirm > 0 and a value below the hop stop"
            )

    def learn_config(self, *, log_dir: str | None = None, progress: bool = False) -> LearnConfig:
        from refine.learn import LearnConfig, Unstick, get_config

        ppo: Any = self.ppo
        if self.threads != 1:
            ppo = dataclasses.replace(get_config(self.ppo), torch_threads=self.threads)
        return LearnConfig(
            ppo=ppo,
            edge_timesteps=self.timesteps,
            n_eval=self.n_eval,
            n_path_eval=self.n_eval,
            n_check=min(200, self.n_eval),
            seed=self.seed,
            progress=progress,
            log_dir=log_dir,
            shaping=self.shaping,
            deterministic=self.deterministic,
            patience=self.patience or None,
            edge_horizon=self.edge_horizon or None,
            restarts=self.restarts,
            stop_at=self.stop_at,
            hop_stop_at=self.hop_stop or None,
            hop_keep_at=self.hop_keep or None,
            warm_start=self.warm_start,
            confirm=self.confirm,
            unstick=Unstick(self.unstick, self.unstick_steps) if self.unstick else None,
        )

    def refine_config(self) -> RefineConfig:
        from refine.explore import ExploreConfig
        from refine.loop import RefineConfig
        from refine.procedures import Params

        return RefineConfig(
            threshold=self.threshold,
            params=Params(avoid_k=self.avoid_k, margin=self.margin),
            max_refinements=self.max_refinements,
            retries=self.retries,
            route_first=self.route_first,
            until=self.until,
            explore=ExploreConfig(branches=self.branches, hop_horizon=self.hop_horizon),
            seed=self.seed,
        )

    @property
    def layout_seed(self) -> int:
        return self.seed if self.layout < 0 else self.layout

    @classmethod
    def for_target(cls, target: str | None, **given: Any) -> RunConfig:
        """The target's :func:`recommended` options with ``given`` on top."""
        return cls(**(recommended(target) | given))

    def recommended_note(self, target: str) -> str:
        """For the run log: the target's recommended options and where this run departs from
        them or, for the options they leave out, from the defaults ('' when it has none; the
        seed is on the log's first line)."""
        rec = recommended(target)
        if not rec:
            return ""
        other = [_flag(k, getattr(self, k)) for k, v in rec.items() if getattr(self, k) != v]
        other += [
            _flag(f.name, getattr(self, f.name))
            for f in dataclasses.fields(self)
            if f.name not in rec and f.name != "seed" and getattr(self, f.name) != f.default
        ]
        return (
            f"options recommended for {target}: "
            + " ".join(_flag(k, v) for k, v in rec.items())
            + (f" (this run has {' '.join(other)})" if other else " (this run uses them)")
        )

    def replace(self, **changes: Any) -> RunConfig:
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def result_options(self) -> dict[str, Any]:
        """The options the results depend on (the certified export records these)."""
        return {k: v for k, v in self.to_json().items() if k not in PLACEMENT}

    @classmethod
    def from_json(cls, doc: Any, where: str = "run options") -> RunConfig:
        if not isinstance(doc, dict):
            raise _error(f"{where}: expected a table of options, got {type(doc).__name__}")
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(doc) - set(known))
        if unknown:
            raise _error(f"{where}: unknown options {unknown}; known: {sorted(known)}")
        for k, v in doc.items():
            want = type(known[k].default)
            if not _is_a(v, want):
                raise _error(f"{where}: {k} must be a {want.__name__}, got {v!r}")
        return cls(**{**LEGACY, **doc})


def _flag(key: str, value: Any) -> str:
    return f"--{flag(key)} {value}"


def _is_a(value: Any, want: type) -> bool:
    """JSON's types: a bool is not an int, an int is a float."""
    if isinstance(value, bool) or want is bool:
        return isinstance(value, bool) and want is bool
    return isinstance(value, want) or (want is float and isinstance(value, int))
