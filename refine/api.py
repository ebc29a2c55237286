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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from refine.chainfile import Chain, read_chain
from refine.config import RunConfig, default_out
from refine.pathpolicy import PathPolicy, Rollout, load_policy
from spectrl.atomic import atomic_write_text
from spectrl.errors import AutoSpecError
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


def _spec_file(spec: Spec, out: Path | None, seed: int) -> tuple[str, Path]:
    """Where a :class:`Spec` target is saved so that the run can be resumed (from here or the
    CLI): ``<name>.toml`` beside its run directory; an existing different file is refused."""
    out_dir = out if out is not None else default_out(f"{spec.name}.toml", seed)
    path = out_dir.parent / f"{spec.name}.toml"
    text = spec.to_toml()
    if path.exists() and path.read_text(encoding="utf-8") != text:
        raise AutoSpecError(
            f"{path} holds another specification than {spec.name!r}; rename the spec "
            "(Spec.name) or choose another out directory"
        )
    if not path.exists():
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    return str(path), out_dir


def autospec(
    target: str | Path | Spec,
    config: RunConfig | None = None,
    *,
    out: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
    **options: Any,
) -> RunResult:
    """Run AutoSpec on a scenario name, a spec file or a :class:`Spec` (written to the run
    directory first) with ``config`` (default :class:`RunConfig()`, the CLI's defaults)
    changed by ``options`` (e.g. ``timesteps=20_000``); returns the finished run."""
    from refine.app import run_target

    cfg = (config or RunConfig()).replace(**options)
    given = Path(out) if out is not None else None
    if isinstance(target, Spec):
        name, out_dir = _spec_file(target, given, cfg.seed)
    else:
        name = str(target)
        out_dir = given if given is not None else default_out(name, cfg.seed)
    refinement = run_target(name, cfg, out_dir, resume=resume, progress=progress)
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    return RunResult(out_dir, read_chain(out_dir / "certified.json"), summary, refinement)
