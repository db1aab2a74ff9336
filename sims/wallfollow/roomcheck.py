"""Whether a room is one the simulated robot can use, and not beyond what the
simulator holds.

A room passes when:

- it fits the limits below (checked on the map text before any array is
  built, and again on a ``Room``);
- the robot's disc fits at the start: the start lies in a free cell and its
  distance to every wall cell is at least the radius;
- a wall-adjacent cell other than the start cell is reachable: a flood fill
  from the start cell over free cells, 4-connected, the moves a disc of
  radius below half a cell can make (it passes between two side-by-side
  free cells, never through the point where two cells touch diagonally).
  A room where the robot cannot leave its start cell scores the stationary
  penalty of equation (8) ("Evolving Robotic Neuro-Controllers Using Gene
  Expression Programming") for every controller, and its Table I maximum
  is reached by standing still.

Every failure is a one-line ``MapError``: a limit names itself, the other
two the start's row and column (rows count the text's lines from 0, blank
leading lines included).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import MapError
from .robot import DEFAULTS

# Float32 positions below 1024 m keep a resolution of 2**-14 m, well below
# the millimetres a slow robot moves in one step; beyond that the drive's
# small displacements lose bits.
MAX_SIDE = 1024
# Every step of every robot touches each word of the visited-cell set (one
# bit a cell), so the cells bound the work of a step; 2**16 cells is 2048
# words, over a hundred times the 14 of the paper's rooms.
MAX_CELLS = 2**16
# The sensing and collision work of a step, and the padded wall arrays of
# every room stacked with this one, grow with the wall segments.
MAX_SEGMENTS = 1024
# A map file of MAX_SIDE x MAX_SIDE cells with line ends and trailing
# whitespace; a larger file is refused before it is read.
MAX_MAP_BYTES = 4 * 2**20

DEFAULT_RADIUS = DEFAULTS["radius"]


def check_size(n_rows: int, n_cols: int) -> None:
    """Refuse a map beyond ``MAX_SIDE`` per side or ``MAX_CELLS`` in all."""
    if n_rows > MAX_SIDE or n_cols > MAX_SIDE:
        raise MapError(
            f"map of {n_rows} rows x {n_cols} columns is too large: at most {MAX_SIDE} cells a side "
            f"(float32 positions lose precision beyond {MAX_SIDE} m)"
        )
    if n_rows * n_cols > MAX_CELLS:
        raise MapError(
            f"map of {n_rows} rows x {n_cols} columns = {n_rows * n_cols} cells is too large: at most "
            f"{MAX_CELLS} cells (every step of every robot scans the visited set of all cells)"
        )


def check_room(room, radius: float = DEFAULT_RADIUS, row_offset: int = 0) -> None:
    """Refuse ``room`` (a ``Room``) when it is too large or the robot cannot
    use it (see the module docstring).

    Args:
        room: the room.
        radius: the robot's radius in metres (``SimParams.radius``; below
            0.5, so that the disc fits in a cell).
        row_offset: added to the rows named in a message (the blank lines
            above the map in its text).

    Raises:
        MapError: naming the row and column of the start.
    """
    n_rows, n_cols = room.shape
    check_size(n_rows, n_cols)
    if len(room.segments) > MAX_SEGMENTS:
        raise MapError(
            f"room {room.name!r} has {len(room.segments)} wall segments, at most {MAX_SEGMENTS} "
            "(the work of every step grows with them)"
        )
    x, y = float(room.start[0]), float(room.start[1])
    if not (math.isfinite(x) and math.isfinite(y) and 0 <= x < n_cols and 0 <= y < n_rows):
        raise MapError(f"room {room.name!r}: the start ({x:g}, {y:g}) lies outside the map")
    r, c = room.cell_of(x, y)
    where = f"row {r + row_offset}, column {c}"
    if not room.free[r, c]:
        raise MapError(f"room {room.name!r}: the start at {where} is in a wall cell")
    clearance = _clearance(room.free, x, y)
    if clearance < radius:
        raise MapError(
            f"room {room.name!r}: the robot's disc (radius {radius:g} m) does not fit at the start at {where}: "
            f"a wall is {clearance:.3g} m from its centre"
        )
    reached = reachable(room.free, (r, c))
    reached[r, c] = False
    if not (reached & room.wall_adjacent).any():
        raise MapError(
            f"room {room.name!r}: the robot cannot leave its start cell at {where}: no wall-adjacent cell but "
            "the start is reachable (a room needs two free cells side by side)"
        )


def _clearance(free: np.ndarray, x: float, y: float) -> float:
    """Distance from ``(x, y)`` to the nearest wall cell (the map's outside
    counts as wall)."""
    n_rows, n_cols = free.shape
    rows, cols = np.nonzero(~free)
    # Wall cell (r, c) covers x in [c, c+1], y in [R-1-r, R-r].
    dx = np.maximum(np.maximum(cols - x, x - (cols + 1)), 0.0)
    bottom = n_rows - 1 - rows
    dy = np.maximum(np.maximum(bottom - y, y - (bottom + 1)), 0.0)
    outside = min(x, y, n_cols - x, n_rows - y)
    return float(min(outside, np.hypot(dx, dy).min(initial=np.inf)))


def reachable(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Free cells 4-connected to ``start``, by a flood fill."""
    reached = np.zeros_like(free, dtype=bool)
    reached[start] = True
    stack = [start]
    while stack:
        r, c = stack.pop()
        for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= rr < free.shape[0] and 0 <= cc < free.shape[1] and free[rr, cc] and not reached[rr, cc]:
                reached[rr, cc] = True
                stack.append((rr, cc))
    return reached
