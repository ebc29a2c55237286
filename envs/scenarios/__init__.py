"""Scenario registry: ``get_scenario(name, **kwargs)``, ``scenario_names()``.

Each scenario bundles a :class:`~envs.rooms.layout.RoomsLayout`, its regions (``name ->
tuple of (lo, hi) boxes``) and its coarse specs (text); see :mod:`envs.scenarios.base`. The
regions and formulas come from the spec files in ``envs/specs/``; :func:`spec_for` gives the
:class:`~spectrl.specfile.Spec` of a scenario name, a registered env id or a spec file path.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from envs.errors import LayoutError, UnknownEnvError
from envs.scenarios.base import Box, Regions, Scenario, box, complement_boxes
from envs.scenarios.dirl import SPEC_FILES_9, SPEC_FILES_16, dirl9, dirl16
from envs.scenarios.hundred import RANDOM_SPEC, hundred, random100_spec, random_hundred
from envs.scenarios.ids import layout_seeded
from envs.scenarios.paper9 import add9, avoid9, or9, past9, reach9
from envs.scenarios.specs import SPEC_DIR, packaged_spec
from spectrl.specfile import Spec, load_spec

#: the Panda scenario has no rooms layout, only its spec file
PANDA_SPEC_FILE = "panda_wall.toml"

SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "reach9": reach9,
    "avoid9": avoid9,
    "add9": add9,
    "past9": past9,
    "or9": or9,
    "dirl9": dirl9,
    "dirl16": dirl16,
    "dirl16_blocked": lambda: dirl16(blocked=True),
    "hundred": hundred,
    "random100": random_hundred,  # needs seed=...
}


def scenario_names() -> list[str]:
    return list(SCENARIOS)


def get_scenario(name: str, **kwargs: Any) -> Scenario:
    """Build a scenario by name (``random100`` takes ``seed=``)."""
    try:
        factory = SCENARIOS[name]
    except KeyError as exc:
        raise unknown(name) from exc
    if name == "random100" and "seed" not in kwargs:
        raise LayoutError("scenario 'random100' needs seed=<int>")
    return factory(**kwargs)


def unknown(name: str) -> UnknownEnvError:
    """The error for a name that is no scenario or shipped id, with the closest ones."""
    from envs.scenarios.ids import PANDA_ID, ROOMS_IDS

    known = [*scenario_names(), "panda_wall", *ROOMS_IDS, PANDA_ID]
    lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name, known, n=3) or [
        lower[k] for k in difflib.get_close_matches(name.lower(), list(lower), n=3)
    ]
    hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
    return UnknownEnvError(f"unknown scenario or env id {name!r}; {hint}known: {known}")


def spec_for(name: str, key: str | None = None, *, seed: int | None = None) -> Spec:
    """The coarse :class:`~spectrl.specfile.Spec` of a scenario.

    ``name``: a scenario name (``reach9``, ``dirl16``, ``random100``, ...; ``panda_wall``), a
    registered id (``autospec/OrRefine9-v0``, ``autospec/PandaWall-v0``) or a path to a spec
    file; ``name:key`` or ``key`` picks one of several specs (``dirl9:spec3``; default the
    first); ``seed`` is random100's layout seed (default 0, as for its env id).
    """
    from envs.scenarios.ids import PANDA_ID, ROOMS_IDS

    if name.endswith(".toml") and Path(name).is_file():
        return load_spec(name)
    if ":" in name and "/" not in name:
        name, key = name.split(":", 1)
    scenario = ROOMS_IDS.get(name, name)
    if scenario in (PANDA_ID, "panda_wall", "panda"):
        if key not in (None, "main"):
            raise LayoutError(f"the Panda scenario has one spec, not {key!r}")
        return packaged_spec(PANDA_SPEC_FILE)
    if scenario not in SCENARIOS:
        raise unknown(name)
    extra = {"seed": 0 if seed is None else seed} if scenario == "random100" else {}
    return get_scenario(scenario, **extra).load_spec(key)


__all__ = [
    "PANDA_SPEC_FILE",
    "RANDOM_SPEC",
    "SCENARIOS",
    "SPEC_DIR",
    "SPEC_FILES_9",
    "SPEC_FILES_16",
    "Box",
    "Regions",
    "Scenario",
    "add9",
    "avoid9",
    "box",
    "complement_boxes",
    "dirl9",
    "dirl16",
    "get_scenario",
    "hundred",
    "layout_seeded",
    "or9",
    "past9",
    "random100_spec",
    "random_hundred",
    "reach9",
    "scenario_names",
    "spec_for",
]
