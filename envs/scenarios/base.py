"""Scenario data: a rooms layout and its coarse specs.

A scenario's specs (:class:`~spectrl.specfile.Spec`, exact) are the single source of its regions,
its formulas and its start states; they come from the spec files in ``envs/specs/`` (see
:mod:`envs.scenarios.specs`) or, for the randomized 100-rooms layouts, are generated with the
layout. The layout (walls, doors, horizon) is Python. Boxes are a derived view:
:attr:`Scenario.regions` maps each region to its closed boxes ``((lo_x, lo_y), (hi_x, hi_y))``,
plus, for every region ``X`` a formula avoids, ``NOT_X`` (the map minus the interior of ``X``)
for reward hooks and pictures that take unions of boxes.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from envs.errors import LayoutError
from envs.rooms.env import RoomsEnv
from envs.rooms.layout import Room, RoomsLayout
from envs.rooms.sampling import RegionSampler
from envs.scenarios.ids import ROOMS_IDS
from envs.scenarios.specs import (
    Box,
    Regions,
    avoided,
    boxes_of,
    complement_union,
    packaged_spec,
    spec_file,
)
from envs.types import TaskFn
from spectrl.specfile import Spec


def box(lo: Sequence[float], hi: Sequence[float]) -> Box:
    lo_t = tuple(float(v) for v in lo)
    hi_t = tuple(float(v) for v in hi)
    if len(lo_t) != len(hi_t) or not all(a <= b for a, b in zip(lo_t, hi_t, strict=True)):
        raise LayoutError(f"malformed box {lo}, {hi}")
    return lo_t, hi_t


def complement_boxes(outer: Box, inner: Box) -> tuple[Box, ...]:
    """``outer`` minus the interior of ``inner`` (2-D) as up to four closed boxes (they share
    the boundary of ``inner``)."""
    (ox0, oy0), (ox1, oy1) = outer
    (ix0, iy0), (ix1, iy1) = inner
    pieces = [
        ((ox0, oy0), (ix0, oy1)),
        ((ix1, oy0), (ox1, oy1)),
        ((ix0, oy0), (ix1, iy0)),
        ((ix0, iy1), (ix1, oy1)),
    ]
    return tuple(box(lo, hi) for lo, hi in pieces if lo[0] < hi[0] and lo[1] < hi[1])


@dataclass(frozen=True, eq=False)
class Scenario:
    """A rooms scenario.

    ``specs``: named coarse specs (the first is the default); ``spec_files``: for each key, its
    file under ``envs/specs/`` (empty for generated scenarios); build file-backed scenarios
    with :meth:`from_spec_files`. ``failure_mode``/``refinement``: what goes wrong with the
    coarse spec and which AutoSpec procedure is expected to repair it.
    """

    name: str
    layout: RoomsLayout
    specs: Mapping[str, Spec]
    description: str = ""
    failure_mode: str = ""
    refinement: str = ""
    facts: Mapping[str, Any] = field(default_factory=dict)
    spec_files: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def from_spec_files(
        cls, name: str, layout: RoomsLayout, files: Mapping[str, str], **meta: Any
    ) -> Scenario:
        """A scenario whose specs are files (``key -> file name`` under ``envs/specs/``);
        ``meta``: the other fields."""
        specs = {k: packaged_spec(f) for k, f in files.items()}
        meta.setdefault("description", next(iter(specs.values())).description or "")
        return cls(name, layout, specs, spec_files=dict(files), **meta)

    def __post_init__(self) -> None:
        if not self.specs:
            raise LayoutError(f"scenario {self.name!r} has no spec")
        if self.spec_files and set(self.spec_files) != set(self.specs):
            raise LayoutError(f"scenario {self.name!r}: spec_files keys differ from specs keys")
        for k, spec in self.specs.items():
            if spec.dim != 2:
                raise LayoutError(f"scenario {self.name!r}: spec {k!r} is not 2-D")

    @property
    def spec(self) -> Spec:
        return next(iter(self.specs.values()))

    @property
    def start_region(self) -> str | None:
        return self.spec.initial

    @functools.cached_property
    def regions(self) -> Regions:
        """Every region of the specs as boxes, with ``NOT_X`` for every avoided ``X``."""
        return spec_regions(self.specs.values(), self.layout)

    # -------------------------------------------------------------- spec files
    @property
    def env_id(self) -> str | None:
        """The registered Gymnasium id of this scenario (None if it has none)."""
        base = "random100" if self.name.startswith("random100") else self.name
        return next((i for i, n in ROOMS_IDS.items() if n == base), None)

    def _key(self, key: str | None) -> str:
        k = next(iter(self.specs)) if key is None else key
        if k not in self.specs:
            raise LayoutError(
                f"scenario {self.name!r} has no spec {k!r}; known: {list(self.specs)}"
            )
        return k

    @property
    def spec_path(self) -> Path | None:
        """The file of the first spec (None for generated scenarios)."""
        return self.spec_paths.get(next(iter(self.specs)))

    @property
    def spec_paths(self) -> dict[str, Path]:
        return {k: spec_file(f) for k, f in self.spec_files.items()}

    def load_spec(self, key: str | None = None) -> Spec:
        """The spec ``specs[key]`` (default: the first), with this scenario's env id (a file
        shared with another env -- DiRL's blocked 16-rooms reuses the 16-rooms files -- gets
        this one's)."""
        spec = self.specs[self._key(key)]
        env = self.env_id
        return spec if env is None or spec.env == env else dataclasses.replace(spec, env=env)

    def region(self, name: str) -> tuple[Box, ...]:
        try:
            return self.regions[name]
        except KeyError as exc:
            raise LayoutError(f"scenario {self.name!r} has no region {name!r}") from exc

    def start_sampler(self, key: str | None = None) -> RegionSampler | None:
        """Uniform over the free part of the spec's initial region (None without one)."""
        spec = self.load_spec(key)
        if spec.initial is None:
            return None
        return RegionSampler(self.layout, spec.regions[spec.initial])

    def make_env(
        self,
        *,
        task: TaskFn | None = None,
        max_episode_steps: int | None = None,
        random_start: bool = True,
        render_mode: str | None = None,
    ) -> RoomsEnv:
        """A single env on this layout; starts drawn from the start region if ``random_start``
        (else the layout's default start); target = the layout's default target."""
        return RoomsEnv(
            self.layout,
            task=task,
            max_episode_steps=max_episode_steps,
            start=self.start_sampler() if random_start else None,
            render_mode=render_mode,
        )

    def render(self, path: str | Path | None = None, **kwargs: Any) -> Any:
        """PNG picture of the layout with this scenario's regions (see
        :func:`envs.rooms.render.render_layout`); ``NOT_*`` complement regions are skipped."""
        from envs.rooms.render import render_layout

        regions = {k: v for k, v in self.regions.items() if not k.startswith("NOT_")}
        kwargs.setdefault("title", self.name)
        return render_layout(self.layout, path, regions=regions, **kwargs)

    def rooms_of(self, name: str) -> list[Room]:
        from envs.rooms.analysis import rooms_in_box

        out: list[Room] = []
        for b in self.region(name):
            out.extend(r for r in rooms_in_box(self.layout, b) if r not in out)
        return out


def spec_regions(specs: Iterable[Spec], layout: RoomsLayout) -> Regions:
    """The boxes of every region of ``specs`` (a name used by several must have the same boxes)
    and ``NOT_X`` for every avoided ``X`` (complement within the map, as boxes)."""
    specs = list(specs)
    regions: Regions = {}
    for spec in specs:
        for rname in spec.regions:
            boxes = boxes_of(spec, rname)
            if regions.setdefault(rname, boxes) != boxes:
                raise LayoutError(f"region {rname!r} differs between spec files ({spec.name!r})")
    (x0, y0), (x1, y1) = layout.extent
    for spec in specs:
        for rname in avoided(spec.formula):
            regions.setdefault(
                f"NOT_{rname}", complement_union(((x0, y0), (x1, y1)), regions[rname])
            )
    return regions
