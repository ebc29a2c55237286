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
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from envs.errors import EnvError
from envs.gym_replay import GymReplayFactory
from envs.observe import FunctionRef, bounds_region, observer_for, outward, show_box
from envs.types import FloatArray
from spectrl.envtable import EnvTable, ObsMap, env_locations
from spectrl.regions import Region
from spectrl.specfile import Spec
from spectrl.tomltext import Locator

#: reset states drawn to check the initial region
RESET_CHECKS = 100


def import_modules(table: EnvTable) -> None:
    for name in table.modules:
        try:
            importlib.import_module(name)
        except Exception as exc:
            raise table.error(
                "modules", f"cannot import {name!r}: {type(exc).__name__}: {exc}"
            ) from exc


#: the action spaces stable-baselines3's PPO acts in
ACTIONS = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary)


def check_id(table: EnvTable) -> gym.envs.registration.EnvSpec:
    """Gymnasium's registration of the id; an unknown id gets Gymnasium's own message."""
    import_modules(table)
    try:
        registered = gym.spec(table.id)
    except gym.error.Error as exc:
        hint = ""
        if table.plain:
            hint = (
                "; if a package registers it, write an [env] table instead: "
                f'id = "{table.id}" and modules = ["<the package>"]'
            )
        elif not table.modules:
            hint = "; if a package registers it, name that package in [env].modules"
        raise table.error("id", f"{exc}{hint}") from exc
    point = registered.entry_point
    where = point.split(":")[0] if isinstance(point, str) else getattr(point, "__module__", "")
    if table.workers and where in ("__main__", "__mp_main__"):
        raise table.error(
            "workers",
            f"{table.id} is registered by the script that runs (its entry point is in "
            "__main__), which worker processes do not run; register it in a module named in "
            "[env].modules, or set workers = 0",
        )
    return registered


@dataclass(frozen=True)
class MakeEnv:
    """``gym.make(id, **kwargs)`` after importing the modules (picklable, for workers)."""

    id: str
    modules: tuple[str, ...]
    kwargs: tuple[tuple[str, Any], ...]

    def __call__(self) -> gym.Env[Any, Any]:
        for name in self.modules:
            importlib.import_module(name)
        try:
            return gym.make(self.id, **dict(self.kwargs))
        except (gym.error.NameNotFound, gym.error.NamespaceNotFound) as exc:
            # checked in the main process, so this is a worker the caller's script is not in
            raise EnvError(
                f"{self.id} is not registered in this process (pid {os.getpid()}): worker "
                "processes import only [env].modules, not the script that registered it; "
                "register the id in a module and name it in [env].modules"
            ) from exc


def outside(spec: Spec, box: Region) -> str | None:
    """The first named region that misses ``box`` (every region must meet the box the
    environment's states live in), or None."""
    return next((n for n, reg in spec.regions.items() if reg.intersect(box).is_empty()), None)


def check_regions(spec: Spec, table: EnvTable, box: Region, shown: str) -> None:
    """Every named region must meet the box the observations live in."""
    if (name := outside(spec, box)) is not None:
        raise table.error(
            f"regions.{name}",
            f"region {name!r} lies outside the observation bounds {shown} of "
            f"{table.id} (the spec reads "
            f"{table.map.describe() if table.map else 'the observation'})",
        )


def check_setter(table: EnvTable, factory: GymReplayFactory) -> None:
    """Restoring reset states (of other seeds) must give back those states."""
    env, observe, setter = factory.spare, factory.recipe.observe, factory.recipe.set_state
    assert setter is not None
    for seed in range(1, 4):
        state = observe(env.reset(seed=seed)[0])[1]
        env.reset(seed=0)
        try:
            back = observe(setter(env, state.copy()))[1]
        except Exception as exc:
            raise table.error(
                "set_state", f"failed on a reset state: {type(exc).__name__}: {exc}"
            ) from exc
        if not np.allclose(back, state, atol=1e-6, rtol=1e-6):
            raise table.error(
                "set_state",
                f"restoring the state {_short(state)} gave {_short(back)}; set_state(env, "
                "state) must put env in that state and return its observation",
            )


def _short(x: FloatArray) -> list[float]:
    return [round(float(v), 4) for v in x]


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
        if isinstance(limit, int) and table.horizon > limit:  # its TimeLimit would cut each edge
            raise table.error(
                "horizon",
                f"{table.horizon} steps per edge, but {table.id} ends its episodes after {limit} "
                f"steps; give horizon <= {limit}, or raise the limit with "
                f"kwargs = {{ max_episode_steps = {table.horizon} }}",
            )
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
        if not isinstance(env.action_space, ACTIONS):
            raise table.error(
                "id",
                f"{table.id} acts in {env.action_space}, which PPO cannot: its action space "
                "must be a Box, Discrete, MultiDiscrete or MultiBinary (wrap the env to "
                "flatten it, and name the wrapper's id)",
            )
        observe, feats, (lo, hi) = observer_for(table, env.observation_space, spec.dim)
        try:
            observe(env.reset(seed=0)[0])
        except Exception as exc:
            raise table.error(
                "map", f"cannot read a reset observation: {type(exc).__name__}: {exc}"
            ) from exc
    finally:
        env.close()
    if table.map is None:  # a Box of dim coordinates, read as it is: say so in the record
        table = dataclasses.replace(table, map=ObsMap(indices=tuple(range(spec.dim))))
    qlo, qhi = outward(lo, hi)
    box = bounds_region(qlo, qhi)
    shown = show_box(qlo, qhi)
    if table.bounds is not None:
        tlo, thi = list(table.bounds[0]), list(table.bounds[1])
        box = box.intersect(bounds_region(tlo, thi))  # type: ignore[arg-type]
        shown = f"{shown} ∩ [env].bounds {show_box(tlo, thi)}"  # type: ignore[arg-type]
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
        f"from states restored by {table.set_state}"
        if table.set_state
        else "by replaying the path policy from the environment's reset"
    )
    assert table.map is not None
    notes = [
        f"environment {table.id}: the spec reads {table.map.describe()}; edges past the source "
        f"start {how}; horizon {factory.horizon} steps per edge",
        check.report(),
    ]
    return spec, factory, notes
