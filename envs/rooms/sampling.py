"""Start states drawn uniformly from the free part of a region of a rooms layout.

The sampler is built from the spec's exact region (a union of polytopes), so a scenario's start
states come from what its spec says. A region that is a union of axis-aligned boxes is sampled
box by box (weighted by area, rejection against the walls); any other region by rejection from
its bounding box. The sampler is a plain object, so factories holding it can be pickled.
"""

from __future__ import annotations

import numpy as np

from envs.errors import LayoutError
from envs.rooms.dynamics import is_free
from envs.rooms.layout import RoomsLayout
from envs.types import Box, FloatArray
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
        # a single box inside one room's interior: plain uniform sampling, no rejection
        r0 = layout.room_of((float(self.lo[0][0]), float(self.lo[0][1])))
        r1 = layout.room_of((float(self.hi[0][0]), float(self.hi[0][1])))
        self.single = self.exact_boxes and len(boxes) == 1 and r0 is not None and r0 == r1

    def _keep(self, pts: FloatArray) -> FloatArray:
        ok = is_free(self.layout, pts)
        if not self.exact_boxes:
            ok &= self.region.contains(pts)
        out: FloatArray = pts[ok]
        return out

    def __call__(self, rng: np.random.Generator, n: int) -> FloatArray:
        if self.single:
            one: FloatArray = self.lo[0] + rng.random((n, 2)) * (self.hi[0] - self.lo[0])
            return one
        out = np.empty((0, 2))
        for _ in range(self.max_rounds):
            k = rng.choice(len(self.lo), size=n, p=self.weights)
            pts = self.lo[k] + rng.random((n, 2)) * (self.hi[k] - self.lo[k])
            out = np.concatenate([out, self._keep(pts)])
            if len(out) >= n:
                return out[:n]
        raise LayoutError("the start region has (almost) no free space")
