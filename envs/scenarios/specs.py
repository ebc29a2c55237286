"""Spec files as the single source of truth for a scenario's regions and formulas.

Every scenario's coarse spec lives in ``envs/specs/<file>.toml`` (package data). A scenario
reads its regions (unions of boxes) and its formula text from there; only the *geometry* (the
rooms layout, the Panda wall) is Python. Complements are written with ``avoid`` in the files;
for the environments' reward hooks (:class:`~envs.rooms.task.BoxReachTask` takes unions of
boxes) every avoided region ``X`` also gets a derived ``NOT_X``: the map minus the interior of
``X`` as closed boxes. ``NOT_X`` differs from ``!X`` only on the boundary of ``X`` (``!X`` is
open), and it is never written to a spec file.

The randomized 100-rooms layout depends on its seed, so its spec is generated
(:func:`spec_from_boxes`); ``envs/specs/random100_seed0.toml`` is the checked-in example.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from envs.errors import LayoutError
from envs.types import Box
from spectrl.formula import Achieve, Ensuring, Formula, FormulaWalker, Not, Or, Seq, literals
from spectrl.regions.rational import exact
from spectrl.specfile import Spec, load_spec, loads_spec
from spectrl.tomltext import key_text, value_text

Regions = dict[str, tuple[Box, ...]]

#: the directory of the packaged spec files
SPEC_DIR = Path(__file__).resolve().parent.parent / "specs"


def spec_file(filename: str) -> Path:
    path = SPEC_DIR / filename
    if not path.is_file():
        raise LayoutError(f"no packaged spec file {filename!r} in {SPEC_DIR}")
    return path


@functools.lru_cache(maxsize=64)
def packaged_spec(filename: str) -> Spec:
    """The parsed spec file ``envs/specs/<filename>`` (cached: specs are immutable)."""
    return load_spec(spec_file(filename))


def boxes_of(spec: Spec, name: str) -> tuple[Box, ...]:
    """Region ``name`` of a spec file as closed boxes: the file must define it as ``box`` or a
    ``union`` of boxes."""
    d = spec.definitions.get(name)
    parts = d.get("union") if isinstance(d, dict) and "union" in d else [d]
    out: list[Box] = []
    for p in parts or []:
        if not (isinstance(p, dict) and set(p) == {"box"}):
            raise LayoutError(
                f"spec {spec.name!r}: region {name!r} is not a box or a union of boxes"
            )
        lo, hi = p["box"]["lo"], p["box"]["hi"]
        out.append((tuple(float(v) for v in lo), tuple(float(v) for v in hi)))
    if not out:
        raise LayoutError(f"spec {spec.name!r} has no region {name!r}")
    return tuple(out)


class _Avoided(FormulaWalker[list[str]]):
    def walk_achieve(self, f: Achieve) -> list[str]:
        return []

    def walk_ensuring(self, f: Ensuring, body: list[str]) -> list[str]:
        own = [a.atom.name for a in literals(f.pred) if isinstance(a, Not)]
        return [*own, *body]

    def walk_seq(self, f: Seq, first: list[str], second: list[str]) -> list[str]:
        return [*first, *second]

    def walk_or(self, f: Or, left: list[str], right: list[str]) -> list[str]:
        return [*left, *right]


def avoided(formula: Formula) -> list[str]:
    """Names of the regions negated in an ``ensuring`` / ``avoid`` predicate, in formula
    order, each once."""
    return list(dict.fromkeys(_Avoided().walk(formula)))


def complement_union(outer: Box, inners: Sequence[Box]) -> tuple[Box, ...]:
    """``outer`` minus the interiors of the 2-D boxes ``inners``, as closed boxes (on the grid
    of all box coordinates; vertical runs of free cells merged, then equal runs side by side)."""
    (ox0, oy0), (ox1, oy1) = outer
    xs = sorted({ox0, ox1, *(min(max(v, ox0), ox1) for b in inners for v in (b[0][0], b[1][0]))})
    ys = sorted({oy0, oy1, *(min(max(v, oy0), oy1) for b in inners for v in (b[0][1], b[1][1]))})

    def free(a: int, b: int) -> bool:
        cx, cy = (xs[a] + xs[a + 1]) / 2, (ys[b] + ys[b + 1]) / 2
        return not any(lo[0] < cx < hi[0] and lo[1] < cy < hi[1] for lo, hi in inners)

    columns: list[list[tuple[int, int]]] = []
    for a in range(len(xs) - 1):
        runs: list[tuple[int, int]] = []
        b = 0
        while b < len(ys) - 1:
            if free(a, b):
                e = b
                while e + 1 < len(ys) - 1 and free(a, e + 1):
                    e += 1
                runs.append((b, e + 1))
                b = e + 1
            else:
                b += 1
        columns.append(runs)
    out: list[Box] = []
    a = 0
    while a < len(columns):
        e = a
        while e + 1 < len(columns) and columns[e + 1] == columns[a]:
            e += 1
        out.extend(((xs[a], ys[r0]), (xs[e + 1], ys[r1])) for r0, r1 in columns[a])
        a = e + 1
    return tuple(out)


def spec_toml(
    name: str,
    regions: Mapping[str, Iterable[Box]],
    formula: str,
    *,
    env: str | None,
    initial: str | None,
    description: str | None = None,
    coords: Sequence[str] | None = None,
    header: Iterable[str] = (),
) -> str:
    """Spec-file text over named unions of boxes (``header`` lines become ``#`` comments; the
    formula text is kept as given)."""
    regs = {k: tuple(v) for k, v in regions.items()}
    if not regs or not all(regs.values()):
        raise LayoutError("a spec needs at least one region and every region a box")
    dim = len(next(iter(regs.values()))[0][0])
    out = [f"# {h}".rstrip() for h in header]
    out.append(f"name = {value_text(name)}")
    if description is not None:
        out.append(f"description = {value_text(description)}")
    if env is not None:
        out.append(f"env = {value_text(env)}")
    out.append(f"dim = {dim}")
    if coords is not None:
        out.append(f"coords = {value_text(list(coords))}")
    if initial is not None:
        out.append(f"initial = {value_text(initial)}")
    out.append(f"formula = {value_text(formula)}")
    for k, boxes in regs.items():
        tables = [
            value_text({"box": {"lo": [exact(x) for x in lo], "hi": [exact(x) for x in hi]}})
            for lo, hi in boxes
        ]
        out += ["", f"[regions.{key_text(k)}]"]
        if len(tables) == 1:
            out.append(tables[0].removeprefix("{ ").removesuffix(" }"))
        else:
            out += ["union = [", *(f"  {t}," for t in tables), "]"]
    return "\n".join(out) + "\n"


def spec_from_boxes(
    name: str,
    regions: Mapping[str, Iterable[Box]],
    formula: str,
    *,
    env: str | None,
    initial: str | None,
    description: str | None = None,
    coords: Sequence[str] | None = None,
) -> Spec:
    """A :class:`~spectrl.specfile.Spec` over named unions of boxes, read through the spec-file
    loader from :func:`spec_toml` text (so it is checked exactly as a file would be; numbers
    are read exactly: ``0.42`` is ``21/50``)."""
    text = spec_toml(
        name, regions, formula, env=env, initial=initial, description=description, coords=coords
    )
    return loads_spec(text, f"<{name}>")
