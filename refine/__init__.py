"""AutoSpec: verified refinement of SpectRL specifications (procedures, loop, CLI).

The Python API (:mod:`refine.api`), with the CLI's defaults::

    import refine
    spec = refine.load_spec("my_spec.toml")
    run = refine.autospec("my_spec.toml", refine.RunConfig(timesteps=20_000), out="runs/mine")
    chain = refine.read_chain("runs/mine/certified.json")
    policy = refine.load_policy("runs/mine")
    action = policy.predict(observation)

The names load lazily: ``python -m refine --verify`` imports this package and must run with the
standard library only.
"""

from __future__ import annotations

from typing import Any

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


def __getattr__(name: str) -> Any:
    if name == "RunConfig":  # importable without numpy
        from refine.config import RunConfig

        return RunConfig
    if name in __all__:
        from refine import api

        return getattr(api, name)
    raise AttributeError(f"module 'refine' has no attribute {name!r}")
