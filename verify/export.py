"""The certified export: a chain of graphs ``G_0 ⇝ G_1 ⇝ … ⇝ G_k``, each step with its witness
and one certificate per obligation, over one shared row table.

``python -m refine --verify FILE`` (or ``python -m verify.checker FILE``) re-derives every
obligation from the graphs and the witnesses and checks every certificate exactly.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spectrl.atomic import atomic_write_text
from spectrl.errors import VerificationError
from spectrl.graph import AbstractGraph
from spectrl.regions import RowTable
from verify.checker import FORMAT, VERSION
from verify.witness import StepReport, Witness


@dataclass
class CertifiedChain:
    """Accumulates verified steps; only a step whose report is ``ok`` can be added."""

    initial: AbstractGraph
    graphs: list[AbstractGraph] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.graphs:
            self.graphs = [self.initial]

    @property
    def current(self) -> AbstractGraph:
        return self.graphs[-1]

    def add(
        self, G_r: AbstractGraph, h: Witness, report: StepReport, info: dict[str, Any] | None = None
    ) -> None:
        if not report.ok:
            raise VerificationError(
                f"refusing to add an unverified step to the certified chain: {report.failure}"
            )
        self.graphs.append(G_r)
        self.steps.append(
            {
                "witness": dict(h),
                "certificates": report.certificates(),
                "info": dict(info or {}),
            }
        )

    def to_json(self, meta: dict[str, Any] | None = None) -> dict[str, Any]:
        table = RowTable(self.initial.dim)
        graphs = [g.to_json(table) for g in self.graphs]
        return {
            "format": FORMAT,
            "version": VERSION,
            "dim": self.initial.dim,
            "meta": dict(meta or {}),
            "rows": table.to_json(),
            "graphs": graphs,
            "steps": self.steps,
        }

    def write(self, path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> Path:
        return write_json_atomic(path, self.to_json(meta))


def write_json_atomic(path: str | os.PathLike[str], doc: Any, indent: int | None = None) -> Path:
    """Write JSON so that a crash leaves either the old file or the new one, never half of one."""
    atomic_write_text(
        path, json.dumps(doc, indent=indent, separators=None if indent else (",", ":"))
    )
    return Path(path)
