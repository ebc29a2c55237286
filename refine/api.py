"""AutoSpec from Python: the entry points, with the CLI's defaults (:class:`RunConfig`).

::

    import refine

    spec = refine.load_spec("my_spec.toml")                   # the spec, checked as text
    run = refine.autospec("my_spec.toml", timesteps=20_000, out="runs/mine")
    run.end_to_end, run.end_to_end_ci                         # what the run measured
    chain = refine.read_chain("runs/mine/certified.json")     # re-checked exactly, tied to its spec
    policy = refine.load_policy("runs/mine")                  # the final path policy
    policy.reset(); action = policy.predict(obs)              # one observation at a time
    policy.rollout(200).p_hat                                 # end-to-end success, measured again

``autospec`` is ``python -m refine run`` (same run directory, summary, pictures, policies,
resume); its keyword options are :class:`RunConfig`'s fields.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from refine.chainfile import Chain, read_chain
from refine.config import RunConfig
from refine.pathpolicy import PathPolicy, Rollout, load_policy
from spectrl.specfile import Spec, load_spec

__all__ = [
    "Chain",
    "PathPolicy",
    "Rollout",
    "RunConfig",
    "RunResult",
    "autospec",
    "load_policy",
    "load_spec",
    "read_chain",
]


# ----------------------------------------------------------------------------- running
@dataclass(frozen=True)
class RunResult:
    """A finished run: its directory, the certified chain and the summary it wrote."""

    path: Path
    chain: Chain
    summary: dict[str, Any]
    refinement: Any  # refine.loop.RefinementRun

    @property
    def end_to_end(self) -> float:
        return float(self.summary["final"]["end_to_end"])

    @property
    def end_to_end_ci(self) -> tuple[float, float]:
        lo, hi = self.summary["final"]["end_to_end_ci"]
        return float(lo), float(hi)

    @property
    def accepted(self) -> int:
        return int(self.summary["refinements_accepted"])

    def policy(self) -> PathPolicy:
        return load_policy(self.path)


def _default_out(target: str, seed: int) -> Path:
    p = Path(target)
    name = p.stem if target.endswith(".toml") or p.exists() else target.replace("/", "_")
    return Path("runs") / f"{name}-seed{seed}"


def autospec(
    target: str | Path | Spec,
    config: RunConfig | None = None,
    *,
    out: str | Path | None = None,
    resume: bool = False,
    quiet: bool = False,
    progress: bool = False,
    **options: Any,
) -> RunResult:
    """Run AutoSpec on a scenario name, a spec file or a :class:`Spec` (written to the run
    directory first) with ``config`` (default :class:`RunConfig()`, the CLI's defaults)
    changed by ``options`` (e.g. ``timesteps=20_000``); returns the finished run."""
    from refine.app import run_target

    cfg = (config or RunConfig()).replace(**options)
    if isinstance(target, Spec):
        out_dir = Path(out) if out is not None else _default_out(f"{target.name}.toml", cfg.seed)
        with tempfile.TemporaryDirectory() as tmp:
            spec_file = Path(tmp) / f"{target.name}.toml"
            target.save(spec_file)
            refinement = run_target(
                str(spec_file), cfg, out_dir, resume=resume, quiet=quiet, progress=progress
            )
    else:
        out_dir = Path(out) if out is not None else _default_out(str(target), cfg.seed)
        refinement = run_target(
            str(target), cfg, out_dir, resume=resume, quiet=quiet, progress=progress
        )
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    return RunResult(out_dir, read_chain(out_dir / "certified.json"), summary, refinement)
