"""Per-cell wall lists: each IR ray tested only against the walls it can reach.

The brute-force sensing of ``geometry.ray_distances`` tests every ray
against every wall, so its cost grows with a room's wall count.  Here every
cell of the padded grid keeps the walls (the same ``(c, mid, half)`` rows
as ``RoomArrays.walls``) that come within ``reach`` = radius + sensor range
of some point of the cell, and a robot's rays are tested only against its
cell's list, with the same kernel.

Why the readings stay bit-identical to the brute-force ones: the cell holds
the robot's centre, so any wall hit at a distance up to ``reach`` is in the
list; the per-wall arithmetic is the same; and a minimum over a subset that
contains the argmin is that minimum.  Walls farther than ``reach`` only
change a distance that the reading clips to the sensor range anyway.
Distances are not identical beyond ``reach``, and sensor noise is added
before the clip, so a run with a noise key tests every wall
(``simulate.rollout``).

Lists are padded to one length ``K`` per orientation with a wall of
negative half-extent, which no ray or disc ever touches.  The table is
``(Rp * Cp, 2, K, 3)`` f32, row ``i * Cp + j`` for cell ``(i, j)`` (the
flat index of ``fitness.cell_bit``), and rides in ``RoomArrays.cells``;
``None`` there selects the brute-force path.  ``auto_cells`` adds it to
rooms with more than ``AUTO_MIN_SLOTS`` walls per orientation, where it pays
(``python -m gepjax.experiments.bench_rooms`` times both paths per room).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import custom_batching

from .geometry import NEVER_HIT_WALL, ray_distances_kernel
from .rooms import RoomArrays

PAD_WALL = NEVER_HIT_WALL

# Host-side slack on ``reach`` (metres) for the float32 rounding of the
# distances the kernel computes: more walls in a list never change a reading.
REACH_MARGIN = 1e-3

# ``auto_cells`` adds the lists to rooms with more wall slots per orientation
# than this: up to it the brute-force loop is cheaper than the gather of a
# cell's list, beyond it XLA CPU's loop over the walls slows down several
# times (``python -m gepjax.experiments.bench_rooms``).
AUTO_MIN_SLOTS = 12


def _lists(walls: np.ndarray, a_lo: np.ndarray, b_lo: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """``(near (P, S) bool, rows (S, 3))`` for one orientation: the distinct
    walls ``a = c, |b - mid| <= half`` and which of them come within
    ``reach`` of the unit squares with lower corners ``(a_lo, b_lo)``."""
    w = np.unique(walls, axis=0)
    c, mid, half = (w[:, k].astype(np.float64) for k in range(3))
    da = np.maximum(0.0, np.maximum(c[None] - (a_lo[:, None] + 1.0), a_lo[:, None] - c[None]))
    db = np.maximum(0.0, np.maximum((mid - half)[None] - (b_lo[:, None] + 1.0), b_lo[:, None] - (mid + half)[None]))
    return da * da + db * db <= (reach + REACH_MARGIN) ** 2, w


def cell_walls(arrays: RoomArrays, reach: float, per_cell: int | None = None) -> np.ndarray:
    """The per-cell wall table of one (unstacked) room: ``(Rp * Cp, 2, K, 3)``
    f32 with ``K = per_cell``, or the longest list when None.

    ``reach``: the largest distance from the robot's centre at which a wall
    can change a reading, radius + sensor range (metres, 1.8 for the
    defaults).  Raises ``ValueError`` when a list is longer than
    ``per_cell``."""
    walls = np.asarray(arrays.walls, np.float32)
    if walls.ndim != 3:
        raise ValueError(f"cell_walls takes one room's arrays (walls (2, S, 3)), got walls of shape {walls.shape}")
    rows, cols = np.shape(arrays.cell_class)
    i, j = np.divmod(np.arange(rows * cols, dtype=np.float64), cols)
    # Horizontal walls are y = c along x, vertical ones x = c along y.
    per_o = [_lists(walls[0], i, j, reach), _lists(walls[1], j, i, reach)]
    need = max(int(near.sum(axis=1).max()) for near, _ in per_o)
    k = max(need if per_cell is None else int(per_cell), 1)
    if need > k:
        raise ValueError(f"a cell sees {need} walls of one orientation, more than per_cell={per_cell}")
    table = np.empty((rows * cols, 2, k, 3), np.float32)
    pad = np.asarray(PAD_WALL, np.float32)
    for o, (near, w) in enumerate(per_o):
        extra = max(0, k - len(w))
        near = np.pad(near, ((0, 0), (0, extra)))
        w = np.concatenate([w, np.broadcast_to(pad, (extra, 3))])
        # Each cell's walls first, in the walls' order, then padding.
        order = np.argsort(~near, axis=1, kind="stable")[:, :k]
        hit = np.take_along_axis(near, order, axis=1)
        table[:, o] = np.where(hit[..., None], w[order], pad)
    return table


def with_cells(arrays: RoomArrays, reach: float, per_cell: int | None = None) -> RoomArrays:
    """``arrays`` with ``cells`` set (one room, or rooms stacked on a leading
    axis, their lists padded to one length)."""
    walls = np.asarray(arrays.walls)
    if walls.ndim == 3:
        return arrays._replace(cells=jnp.asarray(cell_walls(arrays, reach, per_cell)))
    one = [jax.tree.map(lambda a, n=n: np.asarray(a)[n], arrays._replace(cells=None)) for n in range(walls.shape[0])]
    tables = [cell_walls(a, reach, per_cell) for a in one]
    k = max(t.shape[2] for t in tables)
    padded = []
    for t in tables:
        pad = np.broadcast_to(np.asarray(PAD_WALL, np.float32), t.shape[:2] + (k - t.shape[2], 3))
        padded.append(np.concatenate([t, pad], axis=2))
    return arrays._replace(cells=jnp.asarray(np.stack(padded)))


def auto_cells(arrays: RoomArrays, reach: float) -> RoomArrays:
    """``with_cells`` for rooms with more than ``AUTO_MIN_SLOTS`` wall slots
    per orientation whose lists are shorter than that, else ``arrays``
    unchanged (brute force)."""
    if arrays.walls.shape[-2] <= AUTO_MIN_SLOTS:
        return arrays._replace(cells=None)
    culled = with_cells(arrays, reach)
    return culled if culled.cells.shape[-2] < arrays.walls.shape[-2] else arrays._replace(cells=None)


def cell_index(x, y, grid_shape: tuple[int, int]):
    """int32 flat index ``floor(y) * Cp + floor(x)`` of the cell holding
    ``(x, y)``, clamped to the grid (poses never leave it)."""
    rows, cols = grid_shape
    i = jnp.clip(jnp.floor(y), 0, rows - 1).astype(jnp.int32)
    j = jnp.clip(jnp.floor(x), 0, cols - 1).astype(jnp.int32)
    return i * cols + j


def _cell_ray_distances_kernel(x, y, cos_t, sin_t, cell, table):
    return ray_distances_kernel(x, y, cos_t, sin_t, jnp.take(table, cell, axis=0, mode="clip"))


@custom_batching.custom_vmap
def _cell_ray_distances(x, y, cos_t, sin_t, cell, table):
    return _cell_ray_distances_kernel(x, y, cos_t, sin_t, cell, table)


@_cell_ray_distances.def_vmap
def _cell_ray_distances_vmap(axis_size, in_batched, x, y, cos_t, sin_t, cell, table):
    robot = (x, y, cos_t, sin_t, cell)
    if any(jnp.ndim(a) > int(b) for a, b in zip(robot, in_batched)):
        axes = [0 if b else None for b in in_batched]
        return jax.vmap(_cell_ray_distances_kernel, in_axes=axes)(x, y, cos_t, sin_t, cell, table), True
    x, y, cos_t, sin_t, cell = (a if b else jnp.broadcast_to(a, (axis_size,)) for a, b in zip(robot, in_batched[:5]))
    # One row gather per robot, then the robots moved to the minor axis, as
    # geometry's batching rules lay them out.  mode="clip": the indices are
    # in range, and jnp.take's default fill mode masks every element.
    if in_batched[5]:
        walls = jax.vmap(lambda t, c: jnp.take(t, c, axis=0, mode="clip"))(table, cell)
    else:
        walls = jnp.take(table, cell, axis=0, mode="clip")
    return ray_distances_kernel(x, y, cos_t, sin_t, jnp.moveaxis(walls, 0, -1)).T, True


def cell_ray_distances(x, y, cos_t, sin_t, room: RoomArrays):
    """``geometry.ray_distances`` against the walls of the robot's cell
    (``room.cells``): the same (8,) distances wherever they are at most the
    table's ``reach``.  One robot; vmap-able (robots minor)."""
    cell = cell_index(x, y, room.cell_class.shape[-2:])
    return _cell_ray_distances(x, y, cos_t, sin_t, cell, room.cells)
