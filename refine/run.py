"""A run directory: everything a refinement run makes, checkpointed as one unit, resumable.

Layout::

    run.json             the target and the run options (restored on --resume)
    spec.toml            the coarse specification as given
    refinement.log       the log (appended to by every process that works on the run)
    current              symlink to the committed checkpoint, checkpoints/<n>
    checkpoints/<n>/     one checkpoint: certified.json, state.json, summary.json, policies/,
                         and checkpoint.json, its manifest (SHA-256 of every file), written last
    certified.json, summary.json, state.json, policies
                         symlinks into current/: what a user reads
    regions_step<k>.png, success.png, graph_initial.png, graph_final.png
    tensorboard/         one sub-run per learn call and trained edge, and run/ per step

A checkpoint is built in ``checkpoints/.<n>.tmp``, renamed to ``checkpoints/<n>`` and committed by
replacing the ``current`` symlink in one ``rename(2)``: a kill at any instant leaves either the
old checkpoint or the new one, with its certified chain, state, summary and policies together.
Opening a run for --resume removes what a kill left behind (``.*.tmp``, uncommitted checkpoint
directories) and refuses a directory whose files disagree.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from refine.config import (
    DEFAULT_SCENARIO,
    RESUMABLE,
    RunConfig,
    default_out,
    flag,
    recorded_target,
)
from refine.learn import EdgePolicy, LearnError, load_policies, save_policies
from refine.learn.policy import policy_file
from spectrl.atomic import atomic_write_text
from spectrl.errors import AutoSpecError
from spectrl.graph import AbstractGraph, EdgeKey
from verify import checker
from verify.export import CertifiedChain

RUN_FORMAT, STATE_FORMAT, CHECKPOINT_FORMAT = (
    "autospec.run",
    "autospec.state",
    "autospec.checkpoint",
)
VERSION = 1
#: the files of a checkpoint a user reads at the top of the run directory
VIEWS = ("certified.json", "summary.json", "state.json", "policies")
#: the files a manifest vouches for (summary.json is a view, rewritten after every attempt)
HASHED = ("certified.json", "state.json", "policies/policies.json")


class RunDirError(AutoSpecError):
    """The run directory cannot be used (exists without --resume, is missing, or is damaged)."""


@dataclass
class Checkpoint:
    """A committed checkpoint, read back and cross-checked."""

    sequence: int
    chain: CertifiedChain
    state: dict[str, Any]
    policies: dict[EdgeKey, EdgePolicy]

    @property
    def phase(self) -> str:
        return str(self.state["phase"])


class RunDir:
    """The run directory at ``path``: :meth:`create` a new one or :meth:`open` one to resume."""

    def __init__(self, path: Path) -> None:
        self.path = path
        #: the policies of the committed checkpoint and their files (linked, not rewritten)
        self._files: dict[EdgeKey, tuple[EdgePolicy, Path]] = {}
        self._lock: IO[bytes] | None = None
        self.t0 = time.perf_counter()

    # ------------------------------------------------------------------ opening
    @classmethod
    def create(cls, path: str | Path, target: str, config: RunConfig, spec_toml: str) -> RunDir:
        run = cls(Path(path))
        if run.path.exists() and not run.path.is_dir():
            raise RunDirError(f"{run.path} is a file, not a run directory; choose another --out")
        if run.path.exists() and any(run.path.iterdir()):
            raise RunDirError(
                f"{run.path} already holds a run; pass --resume to continue it or choose "
                "another --out directory (nothing is overwritten)"
            )
        run.path.mkdir(parents=True, exist_ok=True)
        run.lock()
        atomic_write_text(run.path / "spec.toml", spec_toml)
        run.write_options(target, config)
        return run

    @classmethod
    def open(cls, path: str | Path) -> RunDir:
        """An existing run, for --resume; what a kill left behind is cleaned."""
        run = cls(Path(path))
        read_options(run.path)  # refuses a missing directory or one that holds no run
        run.lock()
        run.clean()
        return run

    def lock(self) -> None:
        """Hold the run for this process (``.lock``, released by :meth:`unlock` or at exit): a
        second process on the same run directory is refused instead of mixing checkpoints."""
        import fcntl

        f = open(self.path / ".lock", "a+b")  # noqa: SIM115 (held until unlock)
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise RunDirError(
                f"{self.path} is in use by another process (wait for it to end, or stop it)"
            ) from None
        self._lock = f

    def unlock(self) -> None:
        f, self._lock = self._lock, None
        if f is not None:
            f.close()

    def write_options(self, target: str, config: RunConfig) -> None:
        doc = {
            "format": RUN_FORMAT,
            "version": VERSION,
            "target": target,
            "options": config.to_json(),
        }
        atomic_write_text(self.path / "run.json", json.dumps(doc, indent=1) + "\n")

    def clean(self) -> None:
        """Remove temporary files and checkpoint directories that were never committed."""
        current = self._current_dir()
        for tmp in self.path.rglob(".*.tmp"):
            if "tensorboard" not in tmp.relative_to(self.path).parts:
                _remove(tmp)
        ckpts = self.path / "checkpoints"
        for d in ckpts.iterdir() if ckpts.is_dir() else ():
            if current is None or d.name != current.name:
                _remove(d)
        if current is not None:
            self._link_views()

    # ------------------------------------------------------------------ reading
    def _current_dir(self) -> Path | None:
        link = self.path / "current"
        if not link.is_symlink():
            for name in ("certified.json", "state.json"):
                if (self.path / name).exists() or (self.path / name).is_symlink():
                    raise RunDirError(
                        f"{self.path}: {name} is there but no committed checkpoint (`current`) "
                        "is: the directory was written by an older version or damaged; it "
                        "cannot be resumed (start a new run with another --out)"
                    )
            return None
        target = self.path / os.readlink(link)
        if not target.is_dir():
            raise RunDirError(f"{self.path}/current points to {target}, which is not there")
        return target

    def checkpoint(self) -> Checkpoint | None:
        """The committed checkpoint, checked against its manifest and across its files;
        ``None`` when the run has none yet."""
        d = self._current_dir()
        if d is None:
            return None
        manifest = _read_json(d / "checkpoint.json", CHECKPOINT_FORMAT)
        for name in HASHED:
            want = manifest.get("files", {}).get(name)
            if not (d / name).is_file() or _sha256(d / name) != want:
                raise RunDirError(
                    f"{d / name} does not match the checkpoint's manifest (changed or missing "
                    "after the checkpoint was written); the run cannot be resumed"
                )
        state = _read_json(d / "state.json", STATE_FORMAT)
        doc = _read_json(d / "certified.json", None)
        chain = _checked_chain(d / "certified.json", doc)
        steps = (manifest.get("steps"), state.get("steps"), len(chain.steps))
        if len(set(steps)) != 1:
            raise RunDirError(
                f"{d}: the manifest, state.json and certified.json disagree on the number of "
                f"verified steps ({steps[0]}, {steps[1]}, {steps[2]}); the run cannot be resumed"
            )
        try:
            policies = load_policies(d / "policies")
        except LearnError as exc:
            raise RunDirError(f"{d}: {exc}") from exc
        graph = chain.current if state.get("phase") == "refine" else chain.graphs[0]
        strange = sorted(e for e in policies if e not in graph.edges)
        if strange:
            raise RunDirError(f"{d}: policies for edges the graph does not have: {strange}")
        self._files = {e: (p, d / "policies" / policy_file(e)) for e, p in policies.items()}
        return Checkpoint(int(manifest["sequence"]), chain, state, policies)

    # ------------------------------------------------------------------ writing
    def commit(
        self,
        chain: CertifiedChain,
        meta: dict[str, Any],
        policies: dict[EdgeKey, EdgePolicy],
        state: dict[str, Any],
        summary: dict[str, Any],
    ) -> Path:
        """Write a new checkpoint and make it the committed one (one atomic rename)."""
        ckpts = self.path / "checkpoints"
        ckpts.mkdir(exist_ok=True)
        old = self._current_dir()
        seq = 1 + (int(old.name) if old is not None else 0)
        tmp = ckpts / f".{seq:06d}.tmp"
        _remove(tmp)
        tmp.mkdir()
        state = {"format": STATE_FORMAT, "version": VERSION, **state, "steps": len(chain.steps)}
        _write_json(tmp / "certified.json", chain.to_json(meta), indent=None)
        _write_json(tmp / "state.json", state)
        _write_json(tmp / "summary.json", summary)
        save_policies(tmp / "policies", policies, link=self._unchanged(policies))
        manifest = {
            "format": CHECKPOINT_FORMAT,
            "version": VERSION,
            "sequence": seq,
            "steps": len(chain.steps),
            "phase": state["phase"],
            "files": {name: _sha256(tmp / name) for name in HASHED},
        }
        _write_json(tmp / "checkpoint.json", manifest)
        _sync_tree(tmp)
        final = ckpts / f"{seq:06d}"
        os.replace(tmp, final)
        _swap_link(self.path / "current", f"checkpoints/{final.name}")  # the commit point
        _sync_tree(self.path, deep=False)
        self._files = {e: (p, final / "policies" / policy_file(e)) for e, p in policies.items()}
        self._link_views()
        if old is not None:
            _remove(old)
        return final

    def _unchanged(self, policies: dict[EdgeKey, EdgePolicy]) -> dict[EdgeKey, Path]:
        """The files of the policies the committed checkpoint already holds (linked)."""
        return {
            e: self._files[e][1] for e, p in policies.items() if self._files.get(e, (0,))[0] is p
        }

    def _link_views(self) -> None:
        for name in VIEWS:
            link = self.path / name
            if not link.is_symlink() or os.readlink(link) != f"current/{name}":
                if link.exists() and not link.is_symlink():
                    raise RunDirError(f"{link} is a file where the run keeps a link into current/")
                _swap_link(link, f"current/{name}")

    def write_summary(self, summary: dict[str, Any]) -> None:
        """Rewrite the committed checkpoint's summary (it also lists the attempts of the step in
        progress; resuming re-runs them)."""
        d = self._current_dir()
        if d is not None:
            _write_json(d / "summary.json", summary)

    def write_text(self, name: str, text: str) -> Path:
        atomic_write_text(self.path / name, text)
        return self.path / name

    def seconds(self) -> float:
        return round(time.perf_counter() - self.t0, 1)


# ---------------------------------------------------------------------- the options
def read_options(path: str | Path) -> tuple[str, RunConfig]:
    """The target and options a run directory was started with (for --resume)."""
    p = Path(path)
    if not p.exists():
        raise RunDirError(f"--resume: {p} does not exist (nothing to resume; drop --resume)")
    if not p.is_dir():
        raise RunDirError(f"--resume: {p} is not a directory")
    if not (p / "run.json").exists():
        what = "is empty" if not any(p.iterdir()) else "holds no run.json"
        raise RunDirError(
            f"--resume: {p} {what}, so it holds no run this version can resume "
            "(start a new run with another --out)"
        )
    doc = _read_json(p / "run.json", RUN_FORMAT)
    target = doc.get("target")
    if not isinstance(target, str):
        raise RunDirError(f"{p / 'run.json'}: no target recorded")
    try:
        return target, RunConfig.from_json(doc.get("options"), f"{p / 'run.json'} options")
    except AutoSpecError as exc:
        raise RunDirError(str(exc)) from exc


def status(path: str | Path) -> str:
    """One line on what a run directory holds (after an interruption)."""
    try:
        run = RunDir(Path(path))
        d = run._current_dir()
        if d is None:
            return "no checkpoint yet"
        m = json.loads((d / "checkpoint.json").read_text(encoding="utf-8"))
        if m.get("phase") == "coarse":
            return "last checkpoint: the coarse learning, part way"
        return f"last checkpoint: {m.get('steps')} verified refinement steps"
    except (OSError, ValueError, AutoSpecError) as exc:
        return f"its state cannot be read ({exc})"


# ---------------------------------------------------------------------- helpers
def _checked_chain(path: Path, doc: Any) -> CertifiedChain:
    try:
        checker.check_export(doc)
    except (checker.Malformed, checker.Refuted) as exc:
        raise RunDirError(f"{path} fails the exact checker: {exc}") from exc
    from refine.anchor import AnchorError, check_anchor

    try:
        check_anchor(doc)  # a resumed chain must still start from the recorded spec
    except AnchorError as exc:
        raise RunDirError(f"{path}: {exc}") from exc
    graphs = [
        AbstractGraph.from_json(g, doc["rows"], f"graphs[{i}]") for i, g in enumerate(doc["graphs"])
    ]
    return CertifiedChain(graphs[0], graphs=graphs, steps=list(doc["steps"]))


def _read_json(path: Path, fmt: str | None) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{path} cannot be read: {exc}") from exc
    if not isinstance(doc, dict) or (fmt is not None and doc.get("format") != fmt):
        raise RunDirError(f"{path} is not an {fmt} file")
    if fmt is not None and doc.get("version") != VERSION:
        raise RunDirError(f"{path}: version {doc.get('version')!r}, this version reads {VERSION}")
    return doc


def _write_json(path: Path, doc: Any, indent: int | None = 1) -> None:
    sep = None if indent else (",", ":")
    atomic_write_text(path, json.dumps(doc, indent=indent, separators=sep) + "\n")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _swap_link(link: Path, target: str) -> None:
    tmp = link.with_name(f".{link.name}.tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    os.symlink(target, tmp)
    os.replace(tmp, link)


def _sync_tree(d: Path, deep: bool = True) -> None:
    """fsync every file and directory under ``d`` (a power cut must not commit a hole)."""
    for p in [*(d.rglob("*") if deep else ()), d]:
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _remove(p: Path) -> None:
    if p.is_symlink() or p.is_file():
        p.unlink()
    elif p.is_dir():
        shutil.rmtree(p)


def resumed_options(
    target: str | None, config: RunConfig | None, out: str | Path | None
) -> tuple[str, RunConfig, Path, dict[str, tuple[Any, Any]]]:
    """The target, options and directory of the run to resume, and the options ``config``
    changes (only :data:`RESUMABLE` ones; any other change is refused)."""
    seed = config.seed if config is not None else 0
    path = Path(out) if out is not None else default_out(target or DEFAULT_SCENARIO, seed)
    saved_target, saved = read_options(path)
    if target is not None and recorded_target(target) != recorded_target(saved_target):
        raise RunDirError(
            f"{path} is a run of {saved_target!r}, not {target!r}; resume it without naming "
            "a target, or start a new run with another --out"
        )
    if config is None:
        return saved_target, saved, path, {}
    changed = {
        f.name: (getattr(saved, f.name), getattr(config, f.name))
        for f in dataclasses.fields(RunConfig)
        if getattr(saved, f.name) != getattr(config, f.name)
    }
    refused = [k for k in changed if k not in RESUMABLE]
    if refused:
        was = ", ".join(f"--{flag(k)} {changed[k][0]}" for k in refused)
        new = ", ".join(f"--{flag(k)} {changed[k][1]}" for k in refused)
        raise RunDirError(
            f"{path} was started with {was}; a resumed run keeps its options, so {new} is "
            "refused (leave it out, or start a new run with another --out; "
            f"{', '.join('--' + flag(k) for k in RESUMABLE)} may change on resume)"
        )
    return saved_target, config, path, changed
