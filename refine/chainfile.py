"""Reading a certified export from Python: :func:`read_chain` checks it exactly (every
certificate, and the tie to the spec it records) and returns the graphs, the spec, its
``[env]`` table and the run's options."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from refine.config import RunConfig
from spectrl.envtable import EnvTable
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph
from spectrl.specfile import Spec, loads_spec
from verify import checker


@dataclass(frozen=True)
class Chain:
    """A certified export, re-checked: ``graphs[0]`` is the coarse spec's graph, ``graphs[-1]``
    the final refinement; ``verdict`` is what the checker and the spec anchor said."""

    path: Path
    graphs: tuple[AbstractGraph, ...]
    steps: tuple[dict[str, Any], ...]
    meta: dict[str, Any]
    spec: Spec | None
    verdict: str

    @property
    def final(self) -> AbstractGraph:
        return self.graphs[-1]

    @property
    def env(self) -> EnvTable | None:
        """The recorded ``[env]`` table (id, kwargs, map), if the spec has one."""
        return None if self.spec is None else self.spec.env_table

    @property
    def config(self) -> RunConfig | None:
        known = {k: v for k, v in self.meta.items() if k in RunConfig.__dataclass_fields__}
        return RunConfig.from_json(known, f"{self.path}: meta") if known else None


def read_chain(path: str | Path) -> Chain:
    """Read a certified export and check it exactly (every certificate, and that it starts from
    the spec it records); raises :class:`~spectrl.errors.AutoSpecError` unless certified."""
    from refine.anchor import AnchorError, check_anchor

    p = Path(path)
    code, what, chain = checker.verify_file(str(p))
    if chain is None or code != 0:
        raise AutoSpecError(f"{p}: {what}")
    try:
        anchored = check_anchor(chain)
    except AnchorError as exc:
        raise AutoSpecError(f"{p}: REFUTED: {exc}") from exc
    doc = json.loads(p.read_text(encoding="utf-8"))
    graphs = tuple(
        AbstractGraph.from_json(g, doc["rows"], f"graphs[{i}]") for i, g in enumerate(doc["graphs"])
    )
    meta = dict(doc.get("meta") or {})
    spec = loads_spec(meta["spec_toml"], f"{p}:meta.spec_toml") if "spec_toml" in meta else None
    verdict = f"{what}; {anchored}" if anchored else f"chain {what}; {checker.NO_SPEC}"
    return Chain(p, graphs, tuple(doc["steps"]), meta, spec, verdict)
