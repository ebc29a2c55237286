"""How a spec sees an environment's observations: the ``[env].map`` on an observation space.

:func:`observer_for` turns the map of an :class:`~spectrl.envtable.EnvTable` into an
:class:`Observe` (policy features and spec-space state of one observation; picklable, so worker
processes use it too) and reads the observation bounds in the spec's coordinates;
:func:`outward` rounds them outward to short rationals (float32 bounds never reach a region
unrounded), and :func:`bounds_region` makes them a region.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import gymnasium as gym
import numpy as np

from envs.types import FloatArray
from spectrl.envtable import EnvTable
from spectrl.regions import Polytope, Region
from spectrl.regions.rational import LIMIT, offset_grid

#: observation bounds beyond this are read as unbounded (float32's max is 3.4e38)
HUGE = 1e9


@dataclass(frozen=True)
class FunctionRef:
    """``package.module:function``, imported where it is called (worker processes too)."""

    path: str

    def load(self) -> Any:
        module, _, name = self.path.partition(":")
        obj: Any = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
        if not callable(obj):
            raise TypeError(f"{self.path} is not callable")
        return obj

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.load()(*args, **kwargs)


@dataclass(frozen=True)
class Observe:
    """Policy features and spec-space state of one observation: ``key`` of a ``Dict`` (or the
    whole observation), flattened; the state is ``indices`` of it, or ``function(obs)``."""

    key: str | None
    indices: tuple[int, ...] | None
    function: FunctionRef | None
    space: gym.spaces.Space[Any]
    dim: int

    def __call__(self, obs: Any) -> tuple[FloatArray, FloatArray]:
        part = obs[self.key] if self.key is not None else obs
        if isinstance(self.space, gym.spaces.Box):
            feats: FloatArray = np.asarray(part, np.float64).reshape(-1)
        else:
            feats = np.asarray(gym.spaces.flatten(self.space, part), np.float64)
        if self.function is not None:
            state: FloatArray = np.asarray(self.function(obs), np.float64).reshape(-1)
            if state.shape != (self.dim,):
                raise ValueError(f"{self.function.path} returned {state.shape[0]} numbers")
            return feats, state
        return feats, feats if self.indices is None else feats[list(self.indices)]


def _part(table: EnvTable, space: gym.spaces.Space[Any]) -> tuple[str | None, Any]:
    """The part of the observation the map reads: a key of a ``Dict`` or the whole."""
    m = table.map
    key = m.key if m is not None else None
    if isinstance(space, gym.spaces.Dict):
        if key is None and (m is None or m.function is None):
            raise table.error(
                "map",
                f"the observation is a Dict with keys {list(space.spaces)}; name one, e.g. "
                f'map = {{ key = "{next(iter(space.spaces))}", indices = [...] }}',
            )
        if key is not None and key not in space.spaces:
            raise table.error(
                "map", f"the observation has no key {key!r}; its keys are {list(space.spaces)}"
            )
        return key, space.spaces[key] if key is not None else space
    if key is not None:
        raise table.error("map", f"the observation is a {type(space).__name__}, not a Dict")
    return None, space


def observer_for(
    table: EnvTable, space: gym.spaces.Space[Any], dim: int
) -> tuple[Observe, gym.spaces.Box, tuple[FloatArray, FloatArray]]:
    """The map of ``table`` on ``space``: the observer, the policy features' space and the
    observation bounds in the spec's coordinates (``±inf`` where unknown)."""
    key, part = _part(table, space)
    flat = gym.spaces.flatten_space(part) if not isinstance(part, gym.spaces.Box) else part
    if not isinstance(flat, gym.spaces.Box):
        raise table.error("map", f"cannot read numbers from the observation space {part}")
    low = np.asarray(flat.low, np.float64).reshape(-1)
    high = np.asarray(flat.high, np.float64).reshape(-1)
    feats = gym.spaces.Box(low, high, dtype=np.float64)
    m = table.map
    if m is not None and m.function is not None:
        fn = FunctionRef(m.function)
        try:
            fn.load()
        except Exception as exc:
            raise table.error("map", f"cannot load {m.function}: {exc}") from exc
        unknown = np.full(dim, np.inf)
        return Observe(None, None, fn, part, dim), feats, (-unknown, unknown)
    n = len(low)
    indices = m.indices if m is not None else None
    if indices is None:
        if n != dim:
            what = "the observation" if key is None else f"observation[{key!r}]"
            raise table.error(
                "map",
                (
                    f"{what} has {n} coordinates but dim = {dim}; choose {dim} of them with "
                    f"indices (e.g. map = {list(range(dim))})"
                    if n > dim
                    else f"{what} has {n} coordinates but dim = {dim}; give dim <= {n}, or "
                    f'compute {dim} numbers from it with map = "package.module:function"'
                ),
            )
        indices_l = list(range(n))
    else:
        bad = [i for i in indices if i >= n]
        if bad:
            raise table.error(
                "map", f"index {bad[0]} is out of range: the observation has {n} coordinates"
            )
        indices_l = list(indices)
    observe = Observe(key, None if indices is None else tuple(indices), None, part, dim)
    return observe, feats, (low[indices_l], high[indices_l])


def outward(lo: FloatArray, hi: FloatArray) -> tuple[list[Fraction | None], list[Fraction | None]]:
    """Bounds as short rationals rounded outward (float32 bounds such as -1.2000000477 become
    -1.200001); ``None`` where a bound is infinite or too large to be one."""

    def one(x: float, up: bool) -> Fraction | None:
        if not math.isfinite(x) or abs(x) >= HUGE:
            return None
        g = offset_grid(abs(x))
        q = Fraction(math.ceil(x * g) if up else math.floor(x * g), g)
        return q if abs(q.numerator) < LIMIT else None

    return [one(float(x), False) for x in lo], [one(float(x), True) for x in hi]


def bounds_region(lo: list[Fraction | None], hi: list[Fraction | None]) -> Region:
    dim = len(lo)
    rows_a: list[list[Fraction]] = []
    rows_b: list[Fraction] = []
    for i in range(dim):
        if hi[i] is not None:
            rows_a.append([Fraction(int(j == i)) for j in range(dim)])
            rows_b.append(hi[i])  # type: ignore[arg-type]
        if lo[i] is not None:
            rows_a.append([Fraction(-int(j == i)) for j in range(dim)])
            rows_b.append(-lo[i])  # type: ignore[operator]
    if not rows_a:
        return Region.universe(dim)
    return Region.lift(Polytope.from_rows(rows_a, rows_b, dim=dim))


def show_box(lo: list[Fraction | None], hi: list[Fraction | None]) -> str:
    def s(q: Fraction | None, inf: str) -> str:
        return inf if q is None else (str(q) if q.denominator == 1 else f"{float(q):.10g}")

    return (
        "[" + ", ".join(f"{s(a, '-inf')}..{s(b, 'inf')}" for a, b in zip(lo, hi, strict=True)) + "]"
    )
