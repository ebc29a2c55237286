"""Any Gymnasium environment as the environment of a spec: the ``[env]`` table made real.

:func:`factory_for` imports the table's modules, checks the id with Gymnasium (its own "Did you
mean" included), makes the environment, builds the map from observations to the spec's
coordinates, rounds the observation bounds outward to short rationals, checks every region
against them and returns a :class:`~envs.gym_replay.GymReplayFactory` (replaying the path
policy, or restoring states through ``set_state``: the fast path). :func:`check_resets` checks
that the environment's own reset states lie in the spec's initial region. Every error is a
:class:`~spectrl.errors.SpecError` naming the spec file, the line and the field.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from envs.gym_replay import GymReplayFactory
from envs.types import FloatArray
from spectrl.envtable import EnvTable, ObsMap, env_locations
from spectrl.regions import Polytope, Region
from spectrl.regions.rational import LIMIT, offset_grid
from spectrl.specfile import Spec
from spectrl.tomltext import Locator

#: reset states drawn to check the initial region
RESET_CHECKS = 100
#: observation bounds beyond this are read as unbounded (float32's max is 3.4e38)
HUGE = 1e9


def import_modules(table: EnvTable) -> None:
    for name in table.modules:
        try:
            importlib.import_module(name)
        except Exception as exc:
            raise table.error(
                "modules", f"cannot import {name!r}: {type(exc).__name__}: {exc}"
            ) from exc


def check_id(table: EnvTable) -> gym.envs.registration.EnvSpec:
    """Gymnasium's registration of the id; an unknown id gets Gymnasium's own message."""
    import_modules(table)
    try:
        return gym.spec(table.id)
    except gym.error.Error as exc:
        hint = (
            ""
            if table.modules
            else "; if a package registers it, name that package in [env].modules"
        )
        raise table.error("id", f"{exc}{hint}") from exc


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

    def __call__(self, *args: Any) -> Any:
        return self.load()(*args)


@dataclass(frozen=True)
class MakeEnv:
    """``gym.make(id, **kwargs)`` after importing the modules (picklable, for workers)."""

    id: str
    modules: tuple[str, ...]
    kwargs: tuple[tuple[str, Any], ...]

    def __call__(self) -> gym.Env[Any, Any]:
        for name in self.modules:
            importlib.import_module(name)
        return gym.make(self.id, **dict(self.kwargs))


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
                f"{what} has {n} coordinates but dim = {dim}; choose {dim} of them with "
                f"indices (e.g. map = {list(range(min(dim, n)))})",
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


def _show_box(lo: list[Fraction | None], hi: list[Fraction | None]) -> str:
    def s(q: Fraction | None, inf: str) -> str:
        return inf if q is None else (str(q) if q.denominator == 1 else f"{float(q):g}")

    return (
        "[" + ", ".join(f"{s(a, '-inf')}..{s(b, 'inf')}" for a, b in zip(lo, hi, strict=True)) + "]"
    )


def check_regions(spec: Spec, table: EnvTable, box: Region, shown: str) -> None:
    """Every named region must meet the box the observations live in."""
    for name, reg in spec.regions.items():
        if reg.intersect(box).is_empty():
            raise table.error(
                f"regions.{name}",
                f"region {name!r} lies outside the observation bounds {shown} of "
                f"{table.id} (map {table.map.describe() if table.map else 'the observation'})",
            )


def check_setter(table: EnvTable, factory: GymReplayFactory) -> None:
    """Restoring a reset state must give back that state."""
    env = factory.spare
    obs, _ = env.reset(seed=0)
    state = factory.recipe.observe(obs)[1]
    assert factory.recipe.set_state is not None
    try:
        back = factory.recipe.observe(factory.recipe.set_state(env, state.copy()))[1]
    except Exception as exc:
        raise table.error(
            "set_state", f"failed on a reset state: {type(exc).__name__}: {exc}"
        ) from exc
    if not np.allclose(back, state, atol=1e-6, rtol=1e-6):
        raise table.error(
            "set_state",
            f"restoring the reset state {state.tolist()} gave {back.tolist()}; set_state(env, "
            "state) must put env in state and return its observation",
        )


def make_env(table: EnvTable) -> tuple[MakeEnv, gym.Env[Any, Any]]:
    """The recipe of a copy and one copy, with the id checked first."""
    check_id(table)
    recipe = MakeEnv(table.id, table.modules, tuple(table.make_kwargs().items()))
    try:
        return recipe, recipe()
    except Exception as exc:
        raise table.error(
            "kwargs" if table.kwargs else "id",
            f"gym.make({table.id!r}, **kwargs) failed: {type(exc).__name__}: {exc}",
        ) from exc


def horizon_of(table: EnvTable, registered: Any) -> int:
    limit = table.make_kwargs().get("max_episode_steps", registered.max_episode_steps)
    if table.horizon is not None:
        return table.horizon
    if not isinstance(limit, int) or limit < 1:
        raise table.error(
            "horizon", f"{table.id} has no episode limit; give the steps per edge (horizon = N)"
        )
    return limit


def factory_for(spec: Spec, table: EnvTable) -> tuple[GymReplayFactory, EnvTable]:
    """The learners' factory for ``spec`` on the environment ``table`` names, after checking
    the id, the map, the bounds and the regions (not the reset states: :func:`check_resets`),
    and the table with its map made explicit."""
    registered = check_id(table)
    recipe, env = make_env(table)
    try:
        observe, feats, (lo, hi) = observer_for(table, env.observation_space, spec.dim)
        try:
            observe(env.reset(seed=0)[0])
        except Exception as exc:
            raise table.error("map", f"cannot read a reset observation: {exc}") from exc
    finally:
        env.close()
    qlo, qhi = outward(lo, hi)
    box = bounds_region(qlo, qhi)
    shown = _show_box(qlo, qhi)
    if table.bounds is not None:
        tlo, thi = list(table.bounds[0]), list(table.bounds[1])
        box = box.intersect(bounds_region(tlo, thi))  # type: ignore[arg-type]
        shown = f"{shown} ∩ [env].bounds {_show_box(tlo, thi)}"  # type: ignore[arg-type]
        if box.is_empty():
            raise table.error("bounds", f"the box lies outside the observation bounds {shown}")
        fb: tuple[FloatArray, FloatArray] | None = (
            np.array([float(x) for x in tlo]),
            np.array([float(x) for x in thi]),
        )
    elif all(q is not None for q in (*qlo, *qhi)):
        fb = (np.array([float(x) for x in qlo]), np.array([float(x) for x in qhi]))  # type: ignore[arg-type]
    else:
        fb = None
    check_regions(spec, table, box, shown)
    setter = FunctionRef(table.set_state) if table.set_state is not None else None
    if setter is not None:
        try:
            setter.load()
        except Exception as exc:
            raise table.error("set_state", f"cannot load {table.set_state}: {exc}") from exc
    factory = GymReplayFactory(
        recipe,
        None,
        spec.dim,
        horizon_of(table, registered),
        fb,
        set_state=setter,
        workers=table.workers,
        observe=observe,
        features=feats,
    )
    if setter is not None:
        check_setter(table, factory)
    if table.map is None:
        table = dataclasses.replace(table, map=ObsMap(indices=tuple(range(spec.dim))))
    return factory, table


@dataclass(frozen=True)
class ResetCheck:
    """How many of ``n`` reset states lie in the source's region."""

    inside: int
    n: int
    region: str
    env: str
    outside: tuple[tuple[float, ...], ...]

    @property
    def share(self) -> float:
        return self.inside / self.n if self.n else 0.0

    def report(self) -> str:
        return (
            f"{self.inside} of {self.n} reset states of {self.env} ({100 * self.share:.0f}%) "
            f"lie in β({self.region})"
        )


def check_resets(
    spec: Spec,
    table: EnvTable,
    factory: GymReplayFactory,
    region: Region,
    name: str,
    seed: int = 0,
    n: int = RESET_CHECKS,
) -> ResetCheck:
    """Draw ``n`` reset states; refuse (a SpecError with the numbers) unless every one lies in
    the source's region ``region`` (named ``name``)."""
    states = factory.initial_states(np.random.default_rng(seed), n)
    inside = region.contains(states, tol=1e-9)
    out = tuple(tuple(round(float(v), 4) for v in s) for s in states[~inside][:3])
    check = ResetCheck(int(inside.sum()), n, name, table.id, out)
    if check.inside < n:
        what = f"regions.{spec.initial}" if spec.initial else "env"
        raise table.error(
            what,
            f"refusing to run: only {check.report()}; e.g. {list(out)} lie outside. Edges out "
            f"of the source start from the environment's own resets, so the spec's initial "
            f"region must contain them: widen {name!r} or change the environment's reset "
            "(its kwargs)",
        )
    return check


# ----------------------------------------------------------------------------- a spec's env
def is_shipped(spec: Spec) -> bool:
    """Whether ``spec.env`` is one of the toolkit's own scenarios (rooms, Panda)."""
    from envs.scenarios import SCENARIOS
    from envs.scenarios.ids import NAMESPACE, PANDA_NAMES, ROOMS_IDS

    env = spec.env or ""
    shipped = (
        env in ROOMS_IDS
        or env in PANDA_NAMES
        or env in SCENARIOS
        or env.startswith(f"{NAMESPACE}/")
    )
    table = spec.env_table
    if shipped and table is not None and table != EnvTable(env):
        raise table.error(
            "id", f"{env!r} is a scenario of the toolkit; write env = {env!r}, with no other fields"
        )
    return shipped


def table_for(spec: Spec, path: Path) -> EnvTable:
    """The spec's ``[env]`` table; for ``env = "<id>"``, a table with that id alone."""
    if spec.env_table is not None:
        return spec.env_table
    text = path.read_text(encoding="utf-8")
    where = env_locations(text)
    loc = Locator(text)
    for name in spec.regions:
        pos = loc.region(name)
        if pos is not None:
            where[f"regions.{name}"] = pos
    return EnvTable(spec.env or "", file=str(path), where=where)


def third_party(spec: Spec, path: Path, seed: int = 0) -> tuple[Spec, GymReplayFactory, list[str]]:
    """The spec (its ``[env]`` table completed: the map made explicit), the factory, and what
    was checked, for a spec on a third-party environment; refuses a spec whose initial region
    misses the environment's own reset states."""
    table = table_for(spec, path)
    factory, table = factory_for(spec, table)
    spec = dataclasses.replace(spec, env_table=table, env=table.id)
    graph = spec.compile()
    try:
        check = check_resets(spec, table, factory, graph.vertices[graph.source], graph.source, seed)
    except BaseException:
        factory.close()
        raise
    how = (
        f"restores states through {table.set_state}"
        if table.set_state
        else "replays the path policy to start edges past the source"
    )
    assert table.map is not None
    notes = [
        f"environment {table.id}: the spec reads {table.map.describe()}; edges {how}; "
        f"horizon {factory.horizon} steps per edge",
        check.report(),
    ]
    return spec, factory, notes
