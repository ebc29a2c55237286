"""Rooms layouts: a grid of square rooms separated by thick walls with doors.

Geometry (all lengths in state units; defaults are DiRL's):

* room ``(i, j)`` (``i`` indexes the x axis, ``j`` the y axis; DiRL's room tuples carry over
  verbatim, DiRL's first coordinate is our ``x``) has the closed interior
  ``[i*P, i*P + R] x [j*P, j*P + R]`` where ``R = room_size`` (8) and ``P = R + wall`` (10);
* between room ``(i, j)`` and ``(i+1, j)`` lies a wall ``x in (i*P + R, (i+1)*P)`` of thickness
  ``wall`` (2); an *x-door* ``xdoors[(i, j)]`` opens the passage
  ``(i*P + R, (i+1)*P) x [j*P + lo, j*P + hi]`` (``lo, hi`` relative to the room, default 3..5);
* likewise a *y-door* ``ydoors[(i, j)]`` joins ``(i, j)`` and ``(i, j+1)`` through
  ``[i*P + lo, i*P + hi] x (j*P + R, (j+1)*P)``;
* the map is ``[0, nx*P - wall] x [0, ny*P - wall]``: the outer border has no wall of its own;
* a door may be one-way: ``direction=+1`` lets the agent pass only towards increasing ``i`` (or
  ``j``), ``-1`` only towards decreasing; the passage cannot be *entered* from the forbidden side.

The free space is the union of the closed room interiors and the open door passages; a move is
allowed iff the straight segment from the old to the new state lies in the free space (see
:mod:`envs.rooms.dynamics`). Moves are at most ``max_speed`` long and ``max_speed < wall`` is
required, so a single move can touch at most one room and one passage.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from envs.errors import LayoutError

Room = tuple[int, int]
Point = tuple[float, float]


@dataclass(frozen=True)
class Door:
    """A door in the wall between two adjacent rooms.

    ``lo``/``hi``: the opening along the wall, relative to the lower-left corner of the room with
    the smaller index (``0 <= lo < hi <= room_size``). ``direction``: 0 two-way, +1 passable only
    towards the room with the larger index, -1 only towards the smaller index.
    """

    lo: float = 3.0
    hi: float = 5.0
    direction: int = 0

    @property
    def width(self) -> float:
        return self.hi - self.lo


DEFAULT_DOOR = Door()


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise LayoutError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class RoomsLayout:
    """An ``nx`` by ``ny`` grid of rooms with doors (see the module docstring for the geometry).

    ``xdoors[(i, j)]`` joins ``(i, j)`` and ``(i+1, j)``; ``ydoors[(i, j)]`` joins ``(i, j)`` and
    ``(i, j+1)``; a missing key is a solid wall. ``start`` is the default start state and
    ``target`` the default target point (both default to the centres of room (0, 0) and of the
    last room); ``horizon`` the default episode length; ``max_speed`` the largest move per step.
    """

    nx: int
    ny: int
    xdoors: Mapping[Room, Door] = field(default_factory=dict)
    ydoors: Mapping[Room, Door] = field(default_factory=dict)
    room_size: float = 8.0
    wall: float = 2.0
    start: Point | None = None
    target: Point | None = None
    horizon: int = 150
    max_speed: float = 1.0
    name: str = "rooms"

    def __post_init__(self) -> None:
        if not (isinstance(self.nx, int | np.integer) and isinstance(self.ny, int | np.integer)):
            raise LayoutError(f"nx, ny must be integers, got {self.nx!r}, {self.ny!r}")
        if self.nx < 1 or self.ny < 1:
            raise LayoutError(f"grid must have at least one room, got {self.nx}x{self.ny}")
        r = _finite("room_size", self.room_size)
        w = _finite("wall", self.wall)
        s = _finite("max_speed", self.max_speed)
        if r <= 0 or w <= 0:
            raise LayoutError(f"room_size and wall must be positive, got {r}, {w}")
        if not 0 < s < w:
            raise LayoutError(f"max_speed must be in (0, wall={w}), got {s}")
        if not isinstance(self.horizon, int | np.integer) or self.horizon < 1:
            raise LayoutError(f"horizon must be a positive integer, got {self.horizon!r}")
        object.__setattr__(self, "xdoors", dict(self.xdoors))
        object.__setattr__(self, "ydoors", dict(self.ydoors))
        for axis, doors, (mi, mj) in (
            ("x", self.xdoors, (self.nx - 1, self.ny)),
            ("y", self.ydoors, (self.nx, self.ny - 1)),
        ):
            for key, door in doors.items():
                if not (isinstance(key, tuple) and len(key) == 2):
                    raise LayoutError(f"{axis}-door key must be a room (i, j), got {key!r}")
                i, j = key
                if not (0 <= i < mi and 0 <= j < mj):
                    raise LayoutError(
                        f"{axis}-door {key} joins a room outside the {self.nx}x{self.ny} grid"
                    )
                if not isinstance(door, Door):
                    raise LayoutError(f"{axis}-door {key} must be a Door, got {door!r}")
                lo = _finite("door lo", door.lo)
                hi = _finite("door hi", door.hi)
                if not 0 <= lo < hi <= r:
                    raise LayoutError(
                        f"{axis}-door {key}: need 0 <= lo < hi <= room_size, got {lo}, {hi}"
                    )
                if door.direction not in (-1, 0, 1):
                    raise LayoutError(f"{axis}-door {key}: direction must be -1, 0 or 1")
        # Precomputed arrays for the vectorised dynamics (padded to nx x ny).
        arrs: dict[str, NDArray[Any]] = {}
        for axis, doors in (("x", self.xdoors), ("y", self.ydoors)):
            is_open = np.zeros((self.nx, self.ny), dtype=bool)
            lo_a = np.zeros((self.nx, self.ny), dtype=np.float64)
            hi_a = np.zeros((self.nx, self.ny), dtype=np.float64)
            dir_a = np.zeros((self.nx, self.ny), dtype=np.int8)
            for (i, j), door in doors.items():
                is_open[i, j] = True
                lo_a[i, j] = door.lo
                hi_a[i, j] = door.hi
                dir_a[i, j] = door.direction
            arrs[f"{axis}_open"] = is_open
            arrs[f"{axis}_lo"] = lo_a
            arrs[f"{axis}_hi"] = hi_a
            arrs[f"{axis}_dir"] = dir_a
        # the six columns classify reads, gathered in one index per point instead of six
        columns = [arrs[f"{a}_{k}"] for a in "xy" for k in ("open", "lo", "hi")]
        arrs["doors"] = np.stack(columns, axis=-1).astype(np.float64)
        # the compiled wall test's door faces (envs.rooms.kernel): x then y, lo, hi, direction
        faces = [np.stack([arrs[f"{a}_{k}"] for k in ("lo", "hi", "dir")], -1) for a in "xy"]
        arrs["faces"] = np.stack(faces).astype(np.float64)
        object.__setattr__(self, "_arrays", arrs)
        start = self.start if self.start is not None else self.room_center((0, 0))
        target = (
            self.target if self.target is not None else self.room_center((self.nx - 1, self.ny - 1))
        )
        object.__setattr__(self, "start", (float(start[0]), float(start[1])))
        object.__setattr__(self, "target", (float(target[0]), float(target[1])))
        if self.room_of(self.start_point) is None:
            raise LayoutError(f"default start {self.start} is not inside a room")
        if not all(math.isfinite(c) for c in self.target_point):
            raise LayoutError(f"default target must be finite, got {self.target}")

    # -- geometry helpers -------------------------------------------------------------------
    @property
    def start_point(self) -> Point:
        """The default start state (never None after construction)."""
        assert self.start is not None
        return self.start

    @property
    def target_point(self) -> Point:
        """The default target point (never None after construction)."""
        assert self.target is not None
        return self.target

    @property
    def period(self) -> float:
        """Distance between the lower-left corners of adjacent rooms (room_size + wall)."""
        return float(self.room_size + self.wall)

    @property
    def extent(self) -> tuple[Point, Point]:
        """Bounding box ``((0, 0), (xmax, ymax))`` of the map."""
        p = self.period
        return (0.0, 0.0), (self.nx * p - self.wall, self.ny * p - self.wall)

    @property
    def rooms(self) -> list[Room]:
        return [(i, j) for i in range(self.nx) for j in range(self.ny)]

    def array(self, key: str) -> NDArray[Any]:
        arrs: dict[str, NDArray[Any]] = self._arrays  # type: ignore[attr-defined]
        return arrs[key]

    def room_box(self, room: Room) -> tuple[Point, Point]:
        """The closed interior ``(lo, hi)`` of a room."""
        self._check_room(room)
        p = self.period
        lo = (room[0] * p, room[1] * p)
        return lo, (lo[0] + self.room_size, lo[1] + self.room_size)

    def room_center(self, room: Room) -> Point:
        self._check_room(room)
        p, h = self.period, self.room_size / 2
        return (room[0] * p + h, room[1] * p + h)

    def center_box(self, room: Room, half: float | None = None) -> tuple[Point, Point]:
        """DiRL's region for a room: a square of half-size ``half`` (default wall/2 = 1) at its
        centre."""
        c = self.room_center(room)
        h = self.wall / 2 if half is None else float(half)
        return (c[0] - h, c[1] - h), (c[0] + h, c[1] + h)

    def block_box(self, room: Room, size: tuple[int, int]) -> tuple[Point, Point]:
        """Box spanning the interiors of the ``size[0] x size[1]`` block of rooms whose lower-left
        room is ``room`` (the walls between them included)."""
        top = (room[0] + size[0] - 1, room[1] + size[1] - 1)
        lo, _ = self.room_box(room)
        _, hi = self.room_box(top)
        return lo, hi

    def door_box(self, axis: str, room: Room) -> tuple[Point, Point]:
        """The passage of the door ``xdoors[room]`` (axis "x") or ``ydoors[room]`` (axis "y")."""
        door = self.door(axis, room)
        if door is None:
            raise LayoutError(f"no {axis}-door at {room}")
        p, r = self.period, self.room_size
        i, j = room
        if axis == "x":
            return (i * p + r, j * p + door.lo), ((i + 1) * p, j * p + door.hi)
        return (i * p + door.lo, j * p + r), (i * p + door.hi, (j + 1) * p)

    def door(self, axis: str, room: Room) -> Door | None:
        if axis == "x":
            return self.xdoors.get(room)
        if axis == "y":
            return self.ydoors.get(room)
        raise LayoutError(f"axis must be 'x' or 'y', got {axis!r}")

    def neighbors(self, room: Room) -> list[Room]:
        """Rooms reachable from ``room`` through one door, respecting one-way doors."""
        i, j = room
        out: list[Room] = []
        for axis, key, other, sign in (
            ("x", (i, j), (i + 1, j), +1),
            ("x", (i - 1, j), (i - 1, j), -1),
            ("y", (i, j), (i, j + 1), +1),
            ("y", (i, j - 1), (i, j - 1), -1),
        ):
            door = self.door(axis, key)
            if door is not None and door.direction in (0, sign):
                out.append(other)
        return out

    def room_of(self, point: Point) -> Room | None:
        """The room whose closed interior contains ``point`` (None in a passage or wall)."""
        p = self.period
        i, j = math.floor(point[0] / p), math.floor(point[1] / p)
        if not (0 <= i < self.nx and 0 <= j < self.ny):
            return None
        if point[0] - i * p <= self.room_size and point[1] - j * p <= self.room_size:
            return (i, j)
        return None

    def _check_room(self, room: Room) -> None:
        if not (0 <= room[0] < self.nx and 0 <= room[1] < self.ny):
            raise LayoutError(f"room {room} is outside the {self.nx}x{self.ny} grid")

    def with_doors(
        self,
        *,
        close: Iterable[tuple[Room, Room]] = (),
        open_: Mapping[tuple[Room, Room], Door] | None = None,
        **changes: object,
    ) -> RoomsLayout:
        """A copy with some doors closed/opened (given as pairs of adjacent rooms) and other
        fields replaced."""
        xd, yd = dict(self.xdoors), dict(self.ydoors)
        for a, b in close:
            axis, key, _ = door_key(a, b)
            (xd if axis == "x" else yd).pop(key, None)
        for (a, b), door in (open_ or {}).items():
            axis, key, sign = door_key(a, b)
            (xd if axis == "x" else yd)[key] = _orient(door, sign)
        fields: dict[str, object] = {
            "nx": self.nx,
            "ny": self.ny,
            "xdoors": xd,
            "ydoors": yd,
            "room_size": self.room_size,
            "wall": self.wall,
            "start": self.start,
            "target": self.target,
            "horizon": self.horizon,
            "max_speed": self.max_speed,
            "name": self.name,
        }
        fields.update(changes)
        return RoomsLayout(**fields)  # type: ignore[arg-type]

    def fingerprint(self) -> tuple[object, ...]:
        """A hashable summary of the whole geometry (equal fingerprints = identical layouts)."""
        return (
            self.nx,
            self.ny,
            self.room_size,
            self.wall,
            self.max_speed,
            self.horizon,
            self.start,
            self.target,
            tuple(sorted((k, v.lo, v.hi, v.direction) for k, v in self.xdoors.items())),
            tuple(sorted((k, v.lo, v.hi, v.direction) for k, v in self.ydoors.items())),
        )


def door_key(a: Room, b: Room) -> tuple[str, Room, int]:
    """For adjacent rooms ``a``, ``b``: the door axis, its key (the lower room) and the sign of
    the direction of travel from ``a`` to ``b``."""
    (ai, aj), (bi, bj) = a, b
    if aj == bj and abs(ai - bi) == 1:
        return "x", (min(ai, bi), aj), (1 if bi > ai else -1)
    if ai == bi and abs(aj - bj) == 1:
        return "y", (ai, min(aj, bj)), (1 if bj > aj else -1)
    raise LayoutError(f"rooms {a} and {b} are not adjacent")


def _orient(door: Door, sign: int) -> Door:
    """A door given for travel ``a -> b``: ``direction=+1`` means one-way from a to b."""
    if door.direction == 0:
        return door
    return Door(door.lo, door.hi, door.direction * sign)


def grid_layout(
    nx: int,
    ny: int,
    *,
    edges: Iterable[tuple[Room, Room]] | None = None,
    closed: Iterable[tuple[Room, Room]] = (),
    doors: Mapping[tuple[Room, Room], Door] | None = None,
    default_door: Door = DEFAULT_DOOR,
    **kwargs: object,
) -> RoomsLayout:
    """Build a layout from pairs of adjacent rooms.

    ``edges``: the rooms joined by a door (DiRL's format); None = every adjacent pair.
    ``closed``: pairs to leave without a door. ``doors``: per-pair door overrides (these also
    open the door); a one-way door ``Door(direction=+1)`` given for the pair ``(a, b)`` lets the
    agent pass only from ``a`` to ``b``. Other keyword arguments go to :class:`RoomsLayout`.
    """
    if edges is None:
        pairs: list[tuple[Room, Room]] = []
        for i in range(nx):
            for j in range(ny):
                if i + 1 < nx:
                    pairs.append(((i, j), (i + 1, j)))
                if j + 1 < ny:
                    pairs.append(((i, j), (i, j + 1)))
    else:
        pairs = [(tuple(a), tuple(b)) for a, b in edges]  # type: ignore[misc]
    closed_keys = {door_key(a, b)[:2] for a, b in closed}
    xd: dict[Room, Door] = {}
    yd: dict[Room, Door] = {}
    for a, b in pairs:
        axis, key, sign = door_key(a, b)
        if (axis, key) in closed_keys:
            continue
        (xd if axis == "x" else yd)[key] = _orient(default_door, sign)
    for (a, b), door in (doors or {}).items():
        axis, key, sign = door_key(a, b)
        (xd if axis == "x" else yd)[key] = _orient(door, sign)
    return RoomsLayout(nx, ny, xd, yd, **kwargs)  # type: ignore[arg-type]
