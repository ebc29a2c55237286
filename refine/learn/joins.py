"""Where a plan's chains join again: the start states of the vertex they end at
(docs/DESIGN.md §7c).

RouteRefine's branches leave a switch's vertex by different chains, one per group of start
states, and the chains often end at the same vertex ``v`` (the edge's target), each arriving
from its own side. DiRL trains ``v``'s out-edges from the states of ``v``'s best incoming
edge only, so the runs of every other chain arrive at states the out-edge never started
from: measured end to end they time out there, while the out-edge's estimate (from its own
pool) looks fine. The start pool of a join is therefore the runs' arrival states of every
chain that ends there, each in proportion to the share of the switch's runs that take it
times the chain's estimated success.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from itertools import pairwise

import numpy as np

from envs.types import FloatArray
from refine.learn.plan import Switch
from refine.learn.rollouts import EdgeRollouts
from spectrl.graph import EdgeKey

#: a chain of a switch: the switch and the chain's index
ChainRef = tuple[Switch, int]


def chain_joins(switches: Iterable[Switch]) -> dict[str, list[ChainRef]]:
    """The vertices at which two or more chains end, with those chains."""
    ends: dict[str, list[ChainRef]] = {}
    for sw in switches:
        for i, c in enumerate(sw.chains):
            ends.setdefault(c[-1], []).append((sw, i))
    return {v: refs for v, refs in ends.items() if len(refs) >= 2}


def last_hop(ref: ChainRef) -> EdgeKey:
    c = ref[0].chains[ref[1]]
    return (c[-2], c[-1])


def arrivals(
    refs: list[ChainRef],
    rollouts: Mapping[EdgeKey, EdgeRollouts],
    starts: Mapping[str, FloatArray],
    n: int,
    rng: np.random.Generator,
) -> FloatArray | None:
    """``n`` states where the runs of the chains ``refs`` arrive at their common end: each
    chain's reach states, weighted by its share of its switch's start states times the
    product of its edges' estimates. ``None`` unless two or more chains arrive."""
    parts: list[FloatArray] = []
    weights: list[float] = []
    for sw, i in refs:
        ro = rollouts.get(last_hop((sw, i)))
        if ro is None or ro.successes == 0 or sw.at not in starts:
            continue
        hops = pairwise(sw.chains[i])
        p = float(np.prod([rollouts[e].p_hat if e in rollouts else 0.0 for e in hops]))
        parts.append(ro.reached_states)
        weights.append(float(sw.shares(starts[sw.at])[i]) * p)
    w = np.asarray(weights)
    if len(parts) < 2 or w.sum() <= 0.0:
        return None
    counts = _apportion(w / w.sum(), n)
    picked = [
        part[rng.choice(len(part), m, replace=m > len(part))]
        for part, m in zip(parts, counts, strict=True)
        if m > 0
    ]
    return np.concatenate(picked)


def _apportion(shares: FloatArray, n: int) -> list[int]:
    """``n`` split by ``shares`` in whole numbers (largest remainders), each at least one for a
    positive share while ``n`` allows: a rare chain's arrivals are still trained from."""
    raw = shares * n
    out = np.floor(raw).astype(int)
    out[(shares > 0) & (out == 0) & (n >= len(shares))] = 1
    for j in np.argsort(-(raw - np.floor(raw)), kind="stable")[: max(0, n - int(out.sum()))]:
        out[j] += 1
    return [int(m) for m in out]
