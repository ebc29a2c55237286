"""The ``[env]`` table of a spec file: which Gymnasium environment the spec is about, and how its
regions see that environment's observations.

::

    [env]
    id = "PointMaze_UMaze-v3"                      # a Gymnasium id
    modules = ["gymnasium_robotics"]               # imported first, so that they register the id
    kwargs = { continuing_task = true }            # gym.make(id, **kwargs)
    map = { key = "observation", indices = [0, 1] } # observation -> the spec's coordinates
    set_state = "envs.maze:set_xy"                 # optional: restore a state (the fast path)
    horizon = 300                                  # steps per edge (default: the id's limit)
    bounds = { lo = [-2.5, -2.5], hi = [2.5, 2.5] } # optional: a box around every reachable state
    workers = 2                                    # optional: step the env copies in 2 processes

``map`` is a list of indices into a ``Box`` observation (``[0, 1]``), a table naming a key of a
``Dict`` observation with optional indices into it, or a ``"package.module:function"`` taking
one observation to ``dim`` numbers. Omitted, a ``Box`` observation with exactly ``dim``
coordinates is used as it is. ``set_state`` names ``function(env, state) -> observation``
(``state``: the spec's coordinates); without it, edges not out of the source start by replaying
the path policy from the environment's own reset.

This module only reads and writes the table (the language imports no environment library);
:mod:`envs.thirdparty` imports the modules, makes the environment and checks the spec against
it. Every error names the file, the line and the field.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from spectrl.errors import AutoSpecError, SpecError
from spectrl.regions.rational import exact
from spectrl.tomltext import BadNumber, key_text, number_text, value_text

ENV_KEYS = ("id", "modules", "kwargs", "map", "set_state", "horizon", "bounds", "workers")
MAP_KEYS = ("key", "indices", "function")
#: ``package.module:function``
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*"
FUNCTION_RE = re.compile(rf"{_DOTTED}:{_DOTTED}")
MODULE_RE = re.compile(_DOTTED)
MAX_MODULES, MAX_INDICES, MAX_WORKERS, MAX_HORIZON = 32, 4096, 64, 10**7

Where = tuple[int, int] | None


@dataclass(frozen=True)
class ObsMap:
    """How the spec's coordinates are read from an observation: ``key`` of a ``Dict``
    observation (``None``: the observation itself), then ``indices`` of its flattened array
    (``None``: all of them), or a ``function`` (``package.module:function``) of the whole
    observation."""

    key: str | None = None
    indices: tuple[int, ...] | None = None
    function: str | None = None

    def describe(self) -> str:
        if self.function is not None:
            return self.function
        of = "the observation" if self.key is None else f"observation[{self.key!r}]"
        return of if self.indices is None else f"coordinates {list(self.indices)} of {of}"

    def to_toml(self) -> str:
        if self.function is not None:
            return value_text(self.function)
        if self.key is None and self.indices is not None:
            return value_text(list(self.indices))
        parts = {} if self.key is None else {"key": self.key}
        if self.indices is not None:
            parts["indices"] = list(self.indices)  # type: ignore[assignment]
        return value_text(parts)

    def to_json(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "indices": None if self.indices is None else list(self.indices),
            "function": self.function,
        }


@dataclass(frozen=True)
class EnvTable:
    """A parsed ``[env]`` table. ``where`` maps each field (and ``regions.NAME``) to its
    (line, column) in ``file``, for messages."""

    id: str
    modules: tuple[str, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    map: ObsMap | None = None
    set_state: str | None = None
    horizon: int | None = None
    bounds: tuple[tuple[Fraction, ...], tuple[Fraction, ...]] | None = None
    workers: int = 0
    file: str = field(default="<string>", compare=False)
    where: Mapping[str, tuple[int, int]] = field(default_factory=dict, compare=False, repr=False)

    def at(self, what: str) -> str:
        """``file:line:col: [env].what`` (or ``regions.NAME``), the head of a message."""
        pos = self.where.get(what.split(".")[0] if not what.startswith("regions.") else what)
        if pos is None and not what.startswith("regions."):
            pos = self.where.get("env")
        loc = f"{self.file}:{pos[0]}:{pos[1]}:" if pos else f"{self.file}:"
        if what == "id" and self.plain:
            return f"{loc} env"
        return f"{loc} {what if what.startswith('regions.') else f'[env].{what}'}"

    @property
    def plain(self) -> bool:
        """Whether the spec wrote ``env = "<id>"`` rather than an ``[env]`` table."""
        return "id" not in self.where and bool(self.where.get("env"))

    def error(self, what: str, message: str) -> SpecError:
        return SpecError(f"{self.at(what)}: {message}")

    def make_kwargs(self) -> dict[str, Any]:
        """``kwargs`` as Python values for ``gym.make`` (decimals become floats)."""
        out: dict[str, Any] = plain(dict(self.kwargs))
        return out

    def to_toml(self) -> list[str]:
        out = ["[env]", f"id = {value_text(self.id)}"]
        if self.modules:
            out.append(f"modules = {value_text(list(self.modules))}")
        if self.kwargs:
            out.append(f"kwargs = {_kwargs_text(self.kwargs)}")
        if self.map is not None:
            out.append(f"map = {self.map.to_toml()}")
        if self.set_state is not None:
            out.append(f"set_state = {value_text(self.set_state)}")
        if self.horizon is not None:
            out.append(f"horizon = {self.horizon}")
        if self.bounds is not None:
            lo, hi = self.bounds
            out.append(f"bounds = {value_text({'lo': list(lo), 'hi': list(hi)})}")
        if self.workers:
            out.append(f"workers = {self.workers}")
        return out

    def to_json(self) -> dict[str, Any]:
        """What an export records about the environment (JSON values)."""
        return {
            "id": self.id,
            "modules": list(self.modules),
            "kwargs": self.make_kwargs(),
            "map": None if self.map is None else self.map.to_json(),
            "set_state": self.set_state,
            "horizon": self.horizon,
            "bounds": None
            if self.bounds is None
            else [[str(x) for x in self.bounds[0]], [str(x) for x in self.bounds[1]]],
        }


def plain(v: Any) -> Any:
    """TOML values as JSON-able Python values: exact decimals become floats."""
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [plain(x) for x in v]
    if isinstance(v, Fraction):
        return float(v)
    return v


def _kwargs_text(v: Any) -> str:
    """``value_text`` that keeps a decimal a float (``1.0`` stays ``1.0``, not ``1``)."""
    if isinstance(v, Fraction):
        return f"{v.numerator}.0" if v.denominator == 1 else number_text(v)
    if isinstance(v, list):
        return "[" + ", ".join(_kwargs_text(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{key_text(k)} = {_kwargs_text(x)}" for k, x in v.items()) + " }"
    return value_text(v)


# ----------------------------------------------------------------------------- reading
def env_locations(text: str) -> dict[str, tuple[int, int]]:
    """(line, column) of ``env`` and of every ``[env]`` field: keys in an ``[env]`` section,
    ``[env.kwargs]``-style sub-table headers and dotted ``env.field`` keys at the top level."""
    out: dict[str, tuple[int, int]] = {}
    section: str | None = ""
    header = re.compile(r"^\s*\[\s*env\s*(?:\.\s*([A-Za-z_]+)\s*)?\]")
    key = re.compile(r"^(\s*)([A-Za-z_]+)\s*[=.]")
    dotted = re.compile(r"^(\s*)env\s*\.\s*([A-Za-z_]+)\s*[=.]")
    for n, line in enumerate(text.splitlines(), 1):
        h = header.match(line)
        if h:
            section = "env"
            out.setdefault("env", (n, 1))
            if h.group(1):
                out.setdefault(h.group(1), (n, line.index(h.group(1)) + 1))
            continue
        if line.lstrip().startswith("["):
            section = None
            continue
        m = dotted.match(line) if section == "" else None
        if m:
            out.setdefault("env", (n, len(m.group(1)) + 1))
            out.setdefault(m.group(2), (n, len(m.group(1)) + 1))
            continue
        m = key.match(line)
        if m and section == "env":
            out.setdefault(m.group(2), (n, len(m.group(1)) + 1))
        elif m and section == "" and m.group(2) == "env":
            out.setdefault("env", (n, len(m.group(1)) + 1))
    return out


def parse_env_table(
    doc: Any, dim: int, file: str, where: Mapping[str, tuple[int, int]]
) -> EnvTable:
    """The ``[env]`` table ``doc`` (as ``tomllib`` read it) of a spec with ``dim`` coordinates."""
    r = _Reader(file, dict(where))
    if not isinstance(doc, dict):
        got = type(doc).__name__
        raise r.fail("env", f"expected a table with {', '.join(ENV_KEYS)}, got {got}")
    for k in doc:
        if k not in ENV_KEYS:
            raise r.fail(k, f"unknown field {k!r}; [env] has {', '.join(ENV_KEYS)}")
    env_id = doc.get("id")
    if not isinstance(env_id, str) or not env_id.strip():
        raise r.fail("id", f"a Gymnasium id is required, got {env_id!r}")
    return EnvTable(
        id=env_id,
        modules=r.modules(doc.get("modules")),
        kwargs=r.kwargs(doc.get("kwargs")),
        map=r.obs_map(doc.get("map"), dim),
        set_state=r.function(doc.get("set_state"), "set_state"),
        horizon=r.integer(doc.get("horizon"), "horizon", 1, MAX_HORIZON),
        bounds=r.bounds(doc.get("bounds"), dim),
        workers=r.integer(doc.get("workers"), "workers", 0, MAX_WORKERS) or 0,
        file=file,
        where=dict(where),
    )


class _Reader:
    def __init__(self, file: str, where: dict[str, tuple[int, int]]) -> None:
        self.table = EnvTable("?", file=file, where=where)

    def fail(self, what: str, message: str) -> SpecError:
        return self.table.error(what, message)

    def modules(self, v: Any) -> tuple[str, ...]:
        if v is None:
            return ()
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or len(v) > MAX_MODULES:
            raise self.fail("modules", f"expected a list of at most {MAX_MODULES} module names")
        for m in v:
            if not isinstance(m, str) or not MODULE_RE.fullmatch(m):
                raise self.fail("modules", f"{m!r} is not a module name such as 'package.module'")
        return tuple(v)

    def kwargs(self, v: Any) -> dict[str, Any]:
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise self.fail("kwargs", f"expected a table of keyword arguments, got {v!r}")
        self.values(v, "kwargs")
        return v

    def values(self, v: Any, what: str) -> None:
        if isinstance(v, BadNumber):
            raise self.fail("kwargs", f"{what} {v.why}")
        if isinstance(v, dict):
            for k, x in v.items():
                self.values(x, f"{what}.{k}")
        elif isinstance(v, list):
            for i, x in enumerate(v):
                self.values(x, f"{what}[{i}]")
        elif not isinstance(v, str | int | float | bool | Fraction):
            raise self.fail("kwargs", f"{what}: {type(v).__name__} values are not supported")

    def function(self, v: Any, what: str) -> str | None:
        if v is None:
            return None
        if not isinstance(v, str) or not FUNCTION_RE.fullmatch(v):
            raise self.fail(what, f"expected 'package.module:function', got {v!r}")
        return v

    def integer(self, v: Any, what: str, lo: int, hi: int) -> int | None:
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            shown = str(float(v)) if isinstance(v, Fraction) else repr(v)  # TOML's decimals
            raise self.fail(what, f"expected an integer from {lo} to {hi}, got {shown}")
        return v

    def indices(self, v: Any) -> tuple[int, ...]:
        ok = isinstance(v, list) and 0 < len(v) <= MAX_INDICES
        if not ok or not all(isinstance(i, int) and not isinstance(i, bool) for i in v):
            raise self.fail("map", f"indices must be a non-empty list of integers, got {v!r}")
        if any(i < 0 for i in v) or len(set(v)) != len(v):
            raise self.fail("map", f"indices must be distinct and >= 0, got {v!r}")
        return tuple(v)

    def obs_map(self, v: Any, dim: int) -> ObsMap | None:
        if v is None:
            return None
        if isinstance(v, str):
            return ObsMap(function=self.function(v, "map"))
        if isinstance(v, list):
            m = ObsMap(indices=self.indices(v))
        elif isinstance(v, dict):
            bad = sorted(set(v) - set(MAP_KEYS))
            if bad:
                raise self.fail("map", f"unknown keys {bad}; a map has key, indices or function")
            if "function" in v:
                if len(v) > 1:
                    raise self.fail("map", "a function map takes the whole observation: no key")
                return ObsMap(function=self.function(v["function"], "map"))
            key = v.get("key")
            if key is not None and (not isinstance(key, str) or not key):
                raise self.fail("map", f"key must be a non-empty string, got {key!r}")
            idx = v.get("indices")
            m = ObsMap(key=key, indices=None if idx is None else self.indices(idx))
        else:
            raise self.fail("map", "expected indices, {key, indices} or 'package.module:function'")
        if m.indices is not None and len(m.indices) != dim:
            raise self.fail(
                "map", f"selects {len(m.indices)} coordinates {list(m.indices)}, but dim = {dim}"
            )
        return m

    def bounds(self, v: Any, dim: int) -> tuple[tuple[Fraction, ...], tuple[Fraction, ...]] | None:
        if v is None:
            return None
        if not isinstance(v, dict) or set(v) != {"lo", "hi"}:
            raise self.fail("bounds", "expected { lo = [...], hi = [...] }")
        out = []
        for k in ("lo", "hi"):
            xs = v[k]
            if not isinstance(xs, list) or len(xs) != dim:
                raise self.fail("bounds", f"{k}: expected {dim} numbers (dim = {dim})")
            try:
                vals = tuple(
                    exact(x if not isinstance(x, BadNumber) else x.text, f"bounds.{k}[{i}]")
                    for i, x in enumerate(xs)
                )
            except AutoSpecError as exc:
                raise self.fail("bounds", str(exc)) from exc
            out.append(vals)
        if not all(a < b for a, b in zip(out[0], out[1], strict=True)):
            raise self.fail("bounds", "every lo must be below its hi")
        return out[0], out[1]
