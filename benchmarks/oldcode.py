"""A module as it was at an earlier commit, for benchmarks that time old code against new in
one process (``place_speed``, ``replay_speed``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    """``git -C ROOT ARGS``'s output, stripped."""
    out = subprocess.run(
        ["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True
    )
    return out.stdout.strip()


def module_at(ref: str, path: str, name: str) -> ModuleType:
    """The file ``path`` (from the repository's root) at commit ``ref``, imported as the
    module ``name`` (registered in ``sys.modules``: dataclasses look their module up)."""
    file = Path(tempfile.mkdtemp()) / f"{name}.py"
    file.write_text(git("show", f"{ref}:{path}") + "\n")
    spec = importlib.util.spec_from_file_location(name, file)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
