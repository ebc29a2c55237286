"""Start states drawn uniformly from the free part of a region of a rooms layout.

The sampler is built from the spec's exact region (a union of polytopes), so a scenario's start
states come from what its spec says. A region that is a union of axis-aligned boxes is sampled
box by box (weighted by area, rejection against the walls); any other region by rejection from
its bounding box. The sampler is a plain object, so factories holding it can be pickled.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from envs.errors import LayoutError
from envs.rooms.dynamics import is_free
from envs.rooms.layout import RoomsLayout
from envs.types import BoolArray, Box, FloatArray
from spectrl.regions import Region


def as_boxes(region: Region) -> tuple[Box, ...] | None:
    """The region as closed axis-aligned boxes, if every piece is one (else None)."""
    out: list[Box] = []
    for p in region.pieces:
        lo = [-np.inf] * p.dim
        hi = [np.inf] * p.dim
        for a, b in zip(p.A, p.b, strict=True):
            nz = [j for j, v in enumerate(a) if v != 0]
            if len(nz) != 1:
                return None
            j = nz[0]
            if a[j] > 0:
                hi[j] = min(hi[j], float(b / a[j]))
            else:
                lo[j] = max(lo[j], float(b / a[j]))
        if not all(np.isfinite(lo)) or not all(np.isfinite(hi)):
            return None
        out.append((tuple(lo), tuple(hi)))
    return tuple(out)


class RegionSampler:
    """``sampler(rng, n) -> (n, 2)``: uniform over the free space inside ``region``."""

    def __init__(self, layout: RoomsLayout, region: Region, max_rounds: int = 1000) -> None:
        if region.dim != 2:
            raise LayoutError(f"a rooms start region must be 2-D, got dimension {region.dim}")
        self.layout = layout
        self.region = region
        self.max_rounds = max_rounds
        boxes = as_boxes(region)
        self.exact_boxes = boxes is not None
        if boxes is None:
            lo, hi = region.bounding_box()
            boxes = ((tuple(float(v) for v in lo), tuple(float(v) for v in hi)),)
        self.lo = np.asarray([b[0] for b in boxes], dtype=np.float64)
        self.hi = np.asarray([b[1] for b in boxes], dtype=np.float64)
        area = np.prod(self.hi - self.lo, axis=1)
        if not np.all(np.isfinite(area)) or not np.all(area > 0):
            raise LayoutError("a start region must have positive, finite area")
        self.weights = area / area.sum()
        # Generator.choice(p=weights) draws searchsorted(cdf, random()); done by hand it is the
        # same draw without choice's checks of p, which cost most of a reset
        cdf = np.cumsum(self.weights)
        self._cdf = cdf / cdf[-1]
        # a single box inside one room's interior: plain uniform sampling, no rejection
        r0 = layout.room_of((float(self.lo[0][0]), float(self.lo[0][1])))
        r1 = layout.room_of((float(self.hi[0][0]), float(self.hi[0][1])))
        self.single = self.exact_boxes and len(boxes) == 1 and r0 is not None and r0 == r1

    def _ok(self, pts: FloatArray) -> BoolArray:
        ok = is_free(self.layout, pts)
        if not self.exact_boxes:
            ok &= self.region.contains(pts)
        return ok

    def _keep(self, pts: FloatArray) -> FloatArray:
        out: FloatArray = pts[self._ok(pts)]
        return out

    def __call__(self, rng: np.random.Generator, n: int) -> FloatArray:
        if self.single:
            one: FloatArray = self.lo[0] + rng.random((n, 2)) * (self.hi[0] - self.lo[0])
            return one
        out = np.empty((0, 2))
        for _ in range(self.max_rounds):
            k = self._boxes(rng, n)
            pts = self.lo[k] + rng.random((n, 2)) * (self.hi[k] - self.lo[k])
            out = np.concatenate([out, self._keep(pts)])
            if len(out) >= n:
                return out[:n]
        raise LayoutError("the start region has (almost) no free space")

    def draw_each(self, rngs: Sequence[np.random.Generator]) -> FloatArray:
        """``[self(rng, 1)[0] for rng in rngs]``, the same draws, but each round's candidates
        are tested against the walls together (a batched env resets many envs at once)."""
        out = np.empty((len(rngs), 2))
        pending = list(range(len(rngs)))
        for _ in range(1 if self.single else self.max_rounds):
            if not pending:
                break
            pts = np.concatenate([self._candidate(rngs[i]) for i in pending])
            ok = np.ones(len(pending), bool) if self.single else self._ok(pts)
            out[[i for i, o in zip(pending, ok, strict=True) if o]] = pts[ok]
            pending = [i for i, o in zip(pending, ok, strict=True) if not o]
        if pending:
            raise LayoutError("the start region has (almost) no free space")
        return out

    def _boxes(self, rng: np.random.Generator, n: int) -> NDArray[np.int64]:
        """``rng.choice(len(boxes), size=n, p=weights)``, draw for draw."""
        return np.asarray(self._cdf.searchsorted(rng.random(n), side="right"), np.int64)

    def _candidate(self, rng: np.random.Generator) -> FloatArray:
        """One candidate point, drawn as ``__call__`` draws it for ``n = 1``."""
        if self.single:
            one: FloatArray = self.lo[0] + rng.random((1, 2)) * (self.hi[0] - self.lo[0])
            return one
        k = self._boxes(rng, 1)
        pts: FloatArray = self.lo[k] + rng.random((1, 2)) * (self.hi[k] - self.lo[k])
        return pts
