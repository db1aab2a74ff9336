"""Rooms as text maps of 1 m cells, their wall segments and wall-adjacent cells.

Paper section IV-A and Table I (the success predicate: 72 wall-adjacent cells
in Environment 1, 76 in Environment 2); docs/design.md (maps as in
simbad's ``addMap``, wall geometry as merged boundary edges, wall-adjacent =
a wall among the 8 neighbours).

Map characters: ``#`` wall, ``.`` free, and exactly one start marker ``>``
``^`` ``<`` ``v`` (a free cell; the robot starts at its centre heading east,
north, west or south).  Coordinates: the map's bottom-left corner is the
origin, x grows to the right and y upwards; the cell in row ``r`` (row 0 is
the text's top line) and column ``c`` of a map with ``R`` rows covers
``x in [c, c+1]`` and ``y in [R-1-r, R-r]``.

Two views of a room:

- ``Room``: a frozen dataclass of NumPy arrays, unpadded, for people, the
  NumPy reference and the renderer.
- ``RoomArrays``: a NamedTuple of ``jnp`` arrays padded to fixed shapes, the
  traced pytree the JAX simulator consumes; rooms padded to the same shapes
  stack into one vmapped axis (``stack_rooms``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Sequence

import jax.numpy as jnp
import numpy as np

from .errors import MapError
from .roomcheck import check_room, check_size, reachable

WALL, FREE = "#", "."
HEADINGS = {">": 0.0, "^": math.pi / 2, "<": math.pi, "v": -math.pi / 2}

# Per-cell class codes of ``RoomArrays.cell_class`` (and ``Room.cell_class``).
CELL_WALL, CELL_WALL_ADJACENT, CELL_FREE = 0, 1, 2

# Bits of the visited-cell set are packed 32 to a uint32 word.
WORD_BITS = 32


@dataclasses.dataclass(frozen=True, eq=False)
class Room:
    """One room, unpadded NumPy arrays (docs/design.md).

    Attributes:
      name: the room's name (``"env1"``, a file stem, or ``"map"``).
      free: ``(R, C)`` bool, ``[row, col]`` in the text's order, True for free
        cells (the start cell included).
      wall_adjacent: ``(R, C)`` bool, free cells with a wall among their 8
        neighbours.
      segments: ``(N, 4)`` float64 ``x1, y1, x2, y2`` metres, the boundary
        edges between wall and free cells merged into maximal straight
        segments (axis-aligned, ``x1 <= x2`` and ``y1 <= y2``).
      start: ``(3,)`` float64 ``x, y, theta`` (metres, radians).
      start_cell: ``(row, col)`` of the start marker.
    """

    name: str
    free: np.ndarray
    wall_adjacent: np.ndarray
    segments: np.ndarray
    start: np.ndarray
    start_cell: tuple[int, int]

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    @property
    def wall_adjacent_count(self) -> int:
        return int(self.wall_adjacent.sum())

    @property
    def max_fitness(self) -> int:
        """Table I's success predicate: every wall-adjacent cell visited."""
        return self.wall_adjacent_count

    @property
    def cell_class(self) -> np.ndarray:
        """``(R, C)`` int8: ``CELL_WALL``, ``CELL_WALL_ADJACENT`` or ``CELL_FREE``."""
        out = np.full(self.shape, CELL_WALL, np.int8)
        out[self.free] = CELL_FREE
        out[self.wall_adjacent] = CELL_WALL_ADJACENT
        return out

    @property
    def corners(self) -> np.ndarray:
        """``(K, 2)`` float64: protruding wall corners, the grid points with
        exactly one wall cell among the four cells around them (the tips of
        protrusions, as seen from the free space)."""
        wall = np.pad(~self.free, 1, constant_values=True)
        # count[i, j] covers map rows i-1..i and columns j-1..j: the grid
        # point x = j, y = R - i.
        count = wall[:-1, :-1].astype(int) + wall[:-1, 1:] + wall[1:, :-1] + wall[1:, 1:]
        rows, cols = np.nonzero(count == 1)
        n_rows = self.shape[0]
        return np.stack([cols.astype(float), n_rows - rows.astype(float)], axis=1).reshape(-1, 2)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """``(row, col)`` of the cell holding the point ``(x, y)``."""
        n_rows = self.shape[0]
        return n_rows - 1 - int(math.floor(y)), int(math.floor(x))

    def arrays(self, max_segments: int | None = 16, grid_shape: tuple[int, int] | None = None) -> "RoomArrays":
        """This room as a padded, traced pytree; see ``RoomArrays``.

        ``max_segments`` fixes the wall axes: ``max_segments // 2`` slots for
        horizontal walls, as many for vertical ones and for protruding
        corners (16 holds both built-in rooms, 4 and 12 segments, so they
        stack).  ``None`` pads nothing (each axis just as long as this room
        needs): fastest for a room run on its own, since every slot costs
        work in every step (``python -m benchmarks.sim_bench``).
        ``grid_shape`` (rows, cols), at least the room's own, fixes the cell
        grid so that rooms of different sizes stack.
        """
        return _room_arrays(self, max_segments, grid_shape)

    def __repr__(self):
        r, c = self.shape
        return (
            f"Room({self.name!r}, {r}x{c}, segments={len(self.segments)}, "
            f"wall_adjacent={self.wall_adjacent_count}, start={tuple(round(float(v), 3) for v in self.start)})"
        )


class RoomArrays(NamedTuple):
    """A room padded to fixed shapes, as the JAX simulator reads it.

    Cells are indexed from the bottom-left: cell ``(i, j)`` covers
    ``x in [j, j+1]``, ``y in [i, i+1]`` and has flat index ``i * Cp + j``,
    where ``(Rp, Cp)`` is the padded grid shape; the robot's cell is then
    pure arithmetic on its position, no gather.  Padding rows and columns
    (above and to the right of the room) are walls.

    Fields (leading room axis added by ``stack_rooms``):
      walls: ``(2, S, 3)`` f32: ``[0]`` the horizontal segments as
        ``(y, x_mid, x_half)``, ``[1]`` the vertical ones with x and y
        swapped, ``(x, y_mid, y_half)`` (see ``geometry``).  Padding repeats a
        real segment of the same orientation, so it can never change a
        minimum distance or add a collision: no mask needed.
      corners: ``(K, 2)`` f32, the protruding corners of the walls (segment
        endpoints with one wall cell among the four around them), the only
        endpoints the swept-disc test needs; padding lies far outside the map.
      cell_class: ``(Rp, Cp)`` int32 class codes indexed ``[i, j]`` from the
        bottom (``CELL_WALL``, ``CELL_WALL_ADJACENT``, ``CELL_FREE``).
      adjacent_bits, free_bits: ``(W,)`` uint32, the wall-adjacent cells and
        the other free cells as bit sets over the flat cell index
        (``W = ceil(Rp * Cp / 32)``).
      start: ``(3,)`` f32 ``x, y, theta``.
      max_fitness: () f32, the room's wall-adjacent cell count.
      cells: ``(Rp * Cp, 2, K, 3)`` f32, per cell the walls its robot's rays
        can reach (``cull.with_cells``), or None (default): rays tested
        against every wall.
    """

    walls: jnp.ndarray
    corners: jnp.ndarray
    cell_class: jnp.ndarray
    adjacent_bits: jnp.ndarray
    free_bits: jnp.ndarray
    start: jnp.ndarray
    max_fitness: jnp.ndarray
    cells: jnp.ndarray | None = None

    @property
    def grid_cols(self) -> int:
        """The padded column count ``Cp`` (static: a shape)."""
        return self.cell_class.shape[-1]


# ---------------------------------------------------------------------------
# Parsing and validation


def room_from_map(text: str, name: str = "map", *, check: bool = True) -> Room:
    """Parse and validate a text map (docs/design.md).

    Trailing whitespace on each line and blank lines at either end are
    ignored; rows in messages count the text's lines from 0, blank leading
    lines included, so row ``r`` is line ``r + 1`` of a map file.  Raises
    ``MapError`` naming the row and column for: unknown characters, ragged
    rows, no start or several starts, a free cell on the border (the map is
    not closed), free cells not 4-connected to the start, a map beyond
    ``roomcheck``'s limits, and (unless ``check`` is False) a room the robot
    cannot use (``roomcheck.check_room``).
    """
    lines = [line.rstrip() for line in text.splitlines()]
    top = 0  # blank lines above the map, added to the rows in messages
    while top < len(lines) and not lines[top]:
        top += 1
    lines = lines[top:]
    while lines and not lines[-1]:
        lines.pop()
    if not lines:
        raise MapError("empty map")
    n_cols = len(lines[0])
    check_size(len(lines), max(len(line) for line in lines))
    starts = []
    for r, line in enumerate(lines):
        if len(line) != n_cols:
            raise MapError(
                f"ragged map: row {r + top} has {len(line)} columns, row {top} has {n_cols} "
                f"(row {r + top}, column {min(len(line), n_cols)})"
            )
        for c, ch in enumerate(line):
            if ch in HEADINGS:
                starts.append((r, c))
            elif ch not in (WALL, FREE):
                raise MapError(f"unknown character {ch!r} at row {r + top}, column {c} (allowed: '#', '.', '>^<v')")
    if not starts:
        raise MapError("no start marker ('>', '^', '<' or 'v') in the map")
    if len(starts) > 1:
        where = ", ".join(f"row {r + top}, column {c}" for r, c in starts)
        raise MapError(f"several start markers: {where}")
    n_rows = len(lines)
    grid = np.array([list(line) for line in lines])
    free = grid != WALL
    border = np.zeros_like(free)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    open_cells = np.argwhere(free & border)
    if len(open_cells):
        r, c = open_cells[0]
        raise MapError(f"map not closed: free cell on the border at row {r + top}, column {c}")
    ((sr, sc),) = starts
    reached = reachable(free, (sr, sc))
    stray = np.argwhere(free & ~reached)
    if len(stray):
        r, c = stray[0]
        enclosed = "the start is enclosed by walls; " if reached.sum() == 1 else ""
        raise MapError(
            f"{enclosed}free cell at row {r + top}, column {c} is not connected (4-connectivity) to the start at "
            f"row {sr + top}, column {sc}"
        )
    wall = ~free
    padded = np.pad(wall, 1, constant_values=True)
    near_wall = np.zeros_like(free)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                near_wall |= padded[1 + dr : 1 + dr + n_rows, 1 + dc : 1 + dc + n_cols]
    wall_adjacent = free & near_wall
    start = np.array([sc + 0.5, n_rows - 1 - sr + 0.5, HEADINGS[grid[sr, sc]]])
    room = Room(
        name=name,
        free=free,
        wall_adjacent=wall_adjacent,
        segments=_merged_segments(free),
        start=start,
        start_cell=(int(sr), int(sc)),
    )
    if check:
        check_room(room, row_offset=top)
    return room


def _merged_segments(free: np.ndarray) -> np.ndarray:
    """Boundary edges between wall and free cells, merged into maximal runs.

    Runs are merged along a grid line regardless of which side the wall is on:
    the union is the same straight segment, and fewer segments mean less work
    per sensor ray."""
    n_rows, n_cols = free.shape
    segs = []
    # Horizontal grid line between text rows r-1 and r lies at y = n_rows - r.
    for r in range(1, n_rows):
        edge = free[r - 1] != free[r]
        for c0, c1 in _runs(edge):
            y = float(n_rows - r)
            segs.append((float(c0), y, float(c1), y))
    # Vertical grid line between columns c-1 and c lies at x = c.
    for c in range(1, n_cols):
        edge = free[:, c - 1] != free[:, c]
        for r0, r1 in _runs(edge):
            x = float(c)
            # Rows r0..r1-1 span y from n_rows - r1 up to n_rows - r0.
            segs.append((x, float(n_rows - r1), x, float(n_rows - r0)))
    return np.array(segs, dtype=np.float64).reshape(-1, 4)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``[start, stop)`` of True in a 1-D bool array."""
    out, start = [], None
    for i, f in enumerate(list(flags) + [False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append((start, i))
            start = None
    return out


# ---------------------------------------------------------------------------
# Padded traced arrays


def _room_arrays(room: Room, max_segments: int | None, grid_shape: tuple[int, int] | None) -> RoomArrays:
    horizontal = room.segments[room.segments[:, 1] == room.segments[:, 3]]
    vertical = room.segments[room.segments[:, 0] == room.segments[:, 2]]
    corners = room.corners
    if max_segments is None:
        per_axis = max(len(horizontal), len(vertical))
        n_corners = len(corners)
    else:
        per_axis = n_corners = max_segments // 2
    for kind, segs in (("horizontal", horizontal), ("vertical", vertical)):
        if len(segs) > per_axis:
            raise ValueError(
                f"room {room.name!r} has {len(segs)} {kind} wall segments ({len(room.segments)} in all), "
                f"more than max_segments={max_segments} allows (max_segments // 2 = {per_axis} per orientation); "
                f"pass a larger max_segments"
            )
    if len(corners) > n_corners:
        raise ValueError(
            f"room {room.name!r} has {len(corners)} protruding wall corners, more than "
            f"max_segments // 2 = {n_corners}; pass a larger max_segments"
        )
    n_rows, n_cols = room.shape
    rows_p, cols_p = grid_shape if grid_shape is not None else (n_rows, n_cols)
    if rows_p < n_rows or cols_p < n_cols:
        raise ValueError(f"grid_shape {grid_shape} is smaller than room {room.name!r}'s {room.shape}")

    def pad(rows, n):
        return np.concatenate([rows, np.repeat(rows[:1], n - len(rows), axis=0)])

    h = pad(horizontal, per_axis)
    v = pad(vertical, per_axis)
    walls = np.stack(
        [
            np.stack([h[:, 1], (h[:, 0] + h[:, 2]) / 2, (h[:, 2] - h[:, 0]) / 2], axis=1),
            np.stack([v[:, 0], (v[:, 1] + v[:, 3]) / 2, (v[:, 3] - v[:, 1]) / 2], axis=1),
        ]
    )
    # Far enough that no chord inside the map comes near, small enough that
    # squared distances stay exact in float32.
    far = np.full((n_corners - len(corners), 2), -1000.0)
    corner_pts = np.concatenate([corners.reshape(-1, 2), far])
    # Flip rows so that index i counts from the bottom (i = floor(y)).
    cls = np.full((rows_p, cols_p), CELL_WALL, np.int32)
    cls[:n_rows, :n_cols] = room.cell_class[::-1]
    flat = cls.reshape(-1)
    return RoomArrays(
        walls=jnp.asarray(walls, jnp.float32),
        corners=jnp.asarray(corner_pts, jnp.float32),
        cell_class=jnp.asarray(cls),
        adjacent_bits=jnp.asarray(_pack_bits(flat == CELL_WALL_ADJACENT)),
        free_bits=jnp.asarray(_pack_bits(flat == CELL_FREE)),
        start=jnp.asarray(room.start, jnp.float32),
        max_fitness=jnp.asarray(room.max_fitness, jnp.float32),
    )


def _pack_bits(flags: np.ndarray) -> np.ndarray:
    """Flat bool array -> uint32 words, bit ``k % 32`` of word ``k // 32``."""
    n_words = -(-len(flags) // WORD_BITS)
    padded = np.zeros(n_words * WORD_BITS, bool)
    padded[: len(flags)] = flags
    weights = (np.uint64(1) << np.arange(WORD_BITS, dtype=np.uint64)).astype(np.uint64)
    words = (padded.reshape(n_words, WORD_BITS).astype(np.uint64) * weights).sum(axis=1)
    return words.astype(np.uint32)


def stack_rooms(
    rooms: Sequence[Room], max_segments: int | None = 16, grid_shape: tuple[int, int] | None = None
) -> RoomArrays:
    """Rooms padded to common shapes and stacked on a leading axis (for vmap).

    ``max_segments=None`` pads to the largest need among the rooms;
    ``grid_shape`` defaults to the largest rows and columns among them."""
    if max_segments is None:
        need = [max(len(a.walls[0]), len(a.corners)) for a in (r.arrays(None) for r in rooms)]
        max_segments = 2 * max(need)
    if grid_shape is None:
        grid_shape = (max(r.shape[0] for r in rooms), max(r.shape[1] for r in rooms))
    arrays = [r.arrays(max_segments, grid_shape) for r in rooms]
    return RoomArrays(*(None if leaves[0] is None else jnp.stack(leaves) for leaves in zip(*arrays)))
