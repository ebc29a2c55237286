"""A run directory: everything a refinement run makes, written atomically, resumable.

Layout::

    spec.toml            the coarse specification as given
    certified.json       the certified export (every graph, witness and certificate so far)
    summary.json         initial/final success with intervals, every refinement tried
    refinement.log       the human-readable log
    regions_step<k>.png  regions before and after accepted step k (2-D specs)
    success.png          end-to-end success and product estimate after each accepted step
    graph_final.png      the final abstract graph
    policies/            the current edge policies (SB3 .zip + JSON configuration)
    tensorboard/         per-edge success curves
    state.json           what resuming needs (tried edges, attempts)
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from refine.learn import LearnResult, load_policies, save_policies
from refine.loop import Attempt
from spectrl.atomic import atomic_write_text
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from verify import checker
from verify.export import CertifiedChain, write_json_atomic


class RunDirError(AutoSpecError):
    """The run directory cannot be used (exists without --resume, or is damaged)."""


class RunDir:
    def __init__(self, path: str | Path, resume: bool = False, quiet: bool = False) -> None:
        self.path = Path(path)
        self.quiet = quiet
        if self.path.exists() and any(self.path.iterdir()) and not resume:
            raise RunDirError(
                f"{self.path} already holds a run; pass --resume to continue it or choose "
                "another --out directory (nothing is overwritten)"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        self.history: list[dict[str, Any]] = []
        self.prior_attempts: list[dict[str, Any]] = []
        self.t0 = time.perf_counter()

    # ------------------------------------------------------------------ log
    def log(self, msg: str) -> None:
        if not self.quiet:
            print(msg, flush=True)
        with open(self.path / "refinement.log", "a", encoding="utf-8") as f:
            f.write(f"{time.strftime('%H:%M:%S')} {msg}\n")

    # ------------------------------------------------------------------ state
    def record(self, label: str, result: LearnResult) -> None:
        self.history.append(
            {
                "label": label,
                "end_to_end": result.end_to_end_p,
                "end_to_end_ci": list(result.end_to_end_ci),
                "product": result.product,
                "product_ci": list(result.product_ci),
                "best_path": list(result.best_path) if result.best_path else None,
                "timesteps": result.total_timesteps,
                "edges": [[a, b, ro.p_hat, ro.n] for (a, b), ro in sorted(result.rollouts.items())],
            }
        )

    def save(
        self,
        chain: CertifiedChain,
        result: LearnResult,
        attempts: list[Attempt],
        done: set[EdgeKey],
        meta: dict[str, Any],
    ) -> None:
        write_json_atomic(self.path / "certified.json", chain.to_json(meta))
        save_policies(self.path / "policies", result.policies)
        state = {
            "meta": meta,
            "done": sorted([list(e) for e in done]),
            "attempts": self.attempts_json(attempts),
            "history": self.history,
        }
        write_json_atomic(self.path / "state.json", state, indent=1)
        self.write_summary(chain, attempts, meta)

    def write_summary(
        self, chain: CertifiedChain, attempts: list[Attempt], meta: dict[str, Any]
    ) -> None:
        summary = {
            **meta,
            "initial": self.history[0] if self.history else None,
            "final": self.history[-1] if self.history else None,
            "history": self.history,
            "refinements_tried": self.attempts_json(attempts),
            "refinements_accepted": len(chain.steps),
            "export": "certified.json",
            "seconds": round(time.perf_counter() - self.t0, 1),
        }
        write_json_atomic(self.path / "summary.json", summary, indent=1)

    def attempts_json(self, attempts: list[Attempt]) -> list[dict[str, Any]]:
        return [*self.prior_attempts, *(a.to_json() for a in attempts)]

    def load(self) -> tuple[CertifiedChain, dict[EdgeKey, Any], set[EdgeKey]]:
        """The certified chain (re-checked by the exact checker), the policies and the tried
        edges of an interrupted run; its attempts and history are kept for the summary."""
        try:
            doc = json.loads((self.path / "certified.json").read_text(encoding="utf-8"))
            state = json.loads((self.path / "state.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RunDirError(
                f"{self.path}: cannot resume, the run files are unreadable: {exc}"
            ) from exc
        try:
            checker.check_export(doc)
        except (checker.Malformed, checker.Refuted) as exc:
            raise RunDirError(f"{self.path}/certified.json fails the exact checker: {exc}") from exc
        from refine.anchor import AnchorError, check_anchor

        try:
            check_anchor(doc)  # a resumed chain must still start from the recorded spec
        except AnchorError as exc:
            raise RunDirError(f"{self.path}/certified.json: {exc}") from exc
        graphs = [
            AbstractGraph.from_json(g, doc["rows"], f"graphs[{i}]")
            for i, g in enumerate(doc["graphs"])
        ]
        chain = CertifiedChain(graphs[0], graphs=graphs, steps=list(doc["steps"]))
        self.history = list(state.get("history", []))
        policies = (
            load_policies(self.path / "policies") if (self.path / "policies").exists() else {}
        )
        done = {(str(a), str(b)) for a, b in state.get("done", [])}
        self.prior_attempts = list(state.get("attempts", []))
        return chain, policies, done

    def save_partial(self, policies: dict[EdgeKey, Any]) -> None:
        """Edge policies trained so far while learning the coarse spec."""
        save_policies(self.path / "policies_partial", policies)

    def load_partial(self) -> dict[EdgeKey, Any]:
        d = self.path / "policies_partial"
        return dict(load_policies(d)) if (d / "policies.json").exists() else {}

    def has_state(self) -> bool:
        return (self.path / "state.json").exists() and (self.path / "certified.json").exists()

    def write_text(self, name: str, text: str) -> Path:
        atomic_write_text(self.path / name, text)
        return self.path / name
