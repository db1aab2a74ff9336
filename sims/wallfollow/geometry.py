"""Ray casting for the IR sensors and the swept-disc collision test, in JAX.

Paper section IV-A and Table II (eight IR sensors, readings 0 to 1.5 m);
docs/design.md (sensors on the perimeter at ``k*pi/4`` counter-clockwise
from the heading, range measured from the perimeter; a step is blocked when
the disc swept along the straight chord from the current to the predicted
centre touches a wall).

Walls come from a grid, so every segment is horizontal or vertical.  The
intersections are the general analytic ones specialised to that case, which
removes every division from the ``[rays, segments]`` inner loop:

- Walls are stored per orientation as ``(c, mid, half)``: the line
  ``a = c`` (``a`` = y for horizontal walls, x for vertical ones) between
  ``b = mid - half`` and ``mid + half`` along the other coordinate.  Vertical
  walls are horizontal ones with x and y swapped, so one routine serves both.
- The eight rays are four lines through the centre (F/B, FL/BR, L/R, BL/FR):
  one signed intersection parameter per line and wall gives the forward ray
  (``t > 0``) and the backward ray (``t < 0``), halving the work.

Layout.  The kernels are dense over ``[4 lines, S walls]`` and ``[S walls]``
with no Python loop over segments and no gathers, and written for a
*trailing* batch shape: with ``(N,)`` arrays the robots lie on the minor
(contiguous) axis.  ``ray_distances`` and ``swept_disc_hits`` are
``custom_vmap`` functions whose batching rule does exactly that, so callers
still write for one robot and ``jax.vmap`` for many: under a plain vmap XLA
CPU loops over short minor axes of 4 lines and a few walls, and with the
robots minor the same arithmetic vectorises.  ``sincos`` is a polynomial
sine/cosine because XLA's CPU ``sin``/``cos`` cost many times a vectorised
``exp``.  docs/performance.md compares both with the alternatives
(robot-steps per second, ``python -m benchmarks.sim_bench``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import custom_batching

# Sensor order F, FL, L, BL, B, BR, R, FR: angle k*pi/4 counter-clockwise from
# the heading (docs/design.md replaces Table II's inconsistent angles).
SENSOR_NAMES = ("F", "FL", "L", "BL", "B", "BR", "R", "FR")
N_SENSORS = 8
# Directions of the four lines F/B, FL/BR, L/R, BL/FR relative to the heading.
LINE_COS = tuple(math.cos(k * math.pi / 4) for k in range(4))
LINE_SIN = tuple(math.sin(k * math.pi / 4) for k in range(4))

# Stand-in distance for "no hit"; anything above range + radius works.
NO_HIT = 1.0e9

# Cody-Waite split of pi/2 (exact leading parts) and the Cephes minimax
# polynomials for sin/cos on [-pi/4, pi/4]: absolute error < 1e-7 for
# |x| <= 1e4 (measured against float64).
_PIO2 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)


def sincos(x):
    """``(sin x, cos x)`` from elementwise polynomials (vectorises on CPU).

    Accurate to 1e-7 for |x| up to 1e4; beyond that (a controller asking for
    absurd turn rates) the result is finite but meaningless, and non-finite
    inputs give NaN, which the step treats as blocked."""
    k = jnp.round(x * (2.0 / math.pi))
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    z = r * r
    s = ((_SIN[0] * z + _SIN[1]) * z + _SIN[2]) * z * r + r
    c = ((_COS[0] * z + _COS[1]) * z + _COS[2]) * z * z - 0.5 * z + 1.0
    q = k - 4.0 * jnp.floor(k * 0.25)  # quadrant 0..3, in floats: no int overflow
    sin = jnp.where(q == 0.0, s, jnp.where(q == 1.0, c, jnp.where(q == 2.0, -s, -c)))
    cos = jnp.where(q == 0.0, c, jnp.where(q == 1.0, -s, jnp.where(q == 2.0, -c, s)))
    return sin, cos


def _trailing(a, n: int):
    """``a`` with ``n`` trailing singleton axes (to broadcast against a
    trailing batch shape)."""
    return jnp.reshape(a, jnp.shape(a) + (1,) * n)


def _min2(a, b):
    return jnp.minimum(a[0], b[0]), jnp.minimum(a[1], b[1])


def _lines_vs_walls(pa, pb, da, db, walls):
    """Forward and backward hit distances ``(4,)+B`` of four lines through
    ``(pa, pb)`` (shape B) with directions ``(da, db)`` (``(4,)+B``) against
    walls ``a = c, |b - mid| <= half`` (``(S, 3)+B`` or broadcastable).

    The line ``p + t d`` meets ``a = c`` at ``t = (c - pa) / da``, at
    ``b = pb + t db``.  A line parallel to the walls has ``1/da`` infinite:
    ``t`` is then infinite (or NaN on the wall's own line) and fails the
    extent test, which is right, since a valid robot never sits on a wall."""
    c, mid, half = walls[:, 0], walls[:, 1], walls[:, 2]  # (S,)+B
    w = c - pa
    u = pb - mid
    t = w[None] * (1.0 / da)[:, None]  # (4, S)+B
    inside = jnp.abs(u[None] + t * db[:, None]) <= half[None]
    cand_f = jnp.where(inside & (t >= 0.0), t, NO_HIT)
    cand_b = jnp.where(inside & (t <= 0.0), -t, NO_HIT)
    # One variadic reduction for both directions: XLA fuses the candidate
    # arithmetic into it, where two jnp.min calls become library reductions
    # over materialised (4, S, N) arrays (docs/performance.md).
    no_hit = jnp.float32(NO_HIT)
    return jax.lax.reduce((cand_f, cand_b), (no_hit, no_hit), _min2, (1,))


def ray_distances_kernel(x, y, cos_t, sin_t, walls):
    """``(8,)+B`` distances from the centres ``(x, y)`` (shape B) along the
    eight sensor rays (order ``SENSOR_NAMES``) to the nearest wall, ``NO_HIT``
    for none.  ``walls``: ``(2, S, 3)`` or ``(2, S, 3)+B``
    (``RoomArrays.walls``: horizontal, then vertical with x and y swapped)."""
    nb = jnp.ndim(x)
    walls = _trailing(walls, nb - (walls.ndim - 3))
    lc = _trailing(jnp.asarray(LINE_COS, jnp.float32), nb)
    ls = _trailing(jnp.asarray(LINE_SIN, jnp.float32), nb)
    dx = cos_t * lc - sin_t * ls  # (4,)+B
    dy = sin_t * lc + cos_t * ls
    hf, hb = _lines_vs_walls(y, x, dy, dx, walls[0])
    vf, vb = _lines_vs_walls(x, y, dx, dy, walls[1])
    return jnp.concatenate([jnp.minimum(hf, vf), jnp.minimum(hb, vb)], axis=0)


def _chord_vs_walls(a0, b0, a1, b1, db_per_da, walls, r2):
    """``(S,)+B`` bool: P1 closer than ``r`` to a wall ``a = c``, or the
    chord ``P0 P1`` crossing it within its extent (coordinates in the
    walls' frame; ``db_per_da`` the chord's slope ``db / da``)."""
    c, mid, half = walls[:, 0], walls[:, 1], walls[:, 2]
    s0, s1 = a0 - c, a1 - c
    gap = jnp.maximum(jnp.abs(b1 - mid) - half, 0.0)
    near_end = gap * gap + s1 * s1 < r2
    # Crossing point's offset from mid: b0 + (c - a0) * db/da - mid.  With
    # da = 0 the slope is infinite or NaN but the sign test is already False.
    crosses = (s0 * s1 < 0.0) & (jnp.abs((b0 - mid) - s0 * db_per_da) <= half)
    return near_end | crosses


def chord_terms(x0, y0, x1, y1):
    """Per-chord constants of the swept-disc test: the slopes ``dx/dy`` and
    ``dy/dx`` and ``1 / |chord|^2`` (guarded for a zero chord).  Computed
    once per robot and step, outside the ``[walls]`` loops."""
    cx, cy = x1 - x0, y1 - y0
    return cx / cy, cy / cx, 1.0 / jnp.maximum(cx * cx + cy * cy, 1e-30)


def swept_disc_hits_kernel(x0, y0, x1, y1, slope_h, slope_v, inv_len2, walls, corners, radius):
    """Bool, shape B: does the disc of ``radius`` swept from ``(x0, y0)`` to
    ``(x1, y1)`` come closer than ``radius`` to a wall?

    The distance between the chord and a wall segment is 0 when they cross,
    else the least endpoint-to-segment distance.  Left out or shared:
    ``P0`` to the walls (the robot only stands where its disc is clear);
    wall endpoints at convex corners of the free region (three wall cells
    around the point), whose distance to a clear chord never beats the walls
    through them; the remaining endpoints, the protruding corners, are
    ``corners`` (``(K, 2)``), tested once each, not once per segment.
    Squared distances, no square roots; a zero-length chord (turning on the
    spot) is guarded, so spinning next to a wall is free.
    ``slope_h, slope_v, inv_len2``: ``chord_terms``.
    """
    nb = jnp.ndim(x0)
    walls = _trailing(walls, nb - (walls.ndim - 3))
    corners = _trailing(corners, nb - (corners.ndim - 2))
    r2 = radius * radius
    h = _chord_vs_walls(y0, x0, y1, x1, slope_h, walls[0], r2)
    v = _chord_vs_walls(x0, y0, x1, y1, slope_v, walls[1], r2)
    cx, cy = x1 - x0, y1 - y0
    qx, qy = corners[:, 0] - x0, corners[:, 1] - y0  # (K,)+B
    u = jnp.clip((qx * cx + qy * cy) * inv_len2, 0.0, 1.0)
    ex, ey = qx - u * cx, qy - u * cy
    near_corner = ex * ex + ey * ey < r2
    return jnp.any(h, axis=0) | jnp.any(v, axis=0) | jnp.any(near_corner, axis=0)


# ---------------------------------------------------------------------------
# One-robot functions whose vmap puts the robots on the minor axis.


def _batch_args(axis_size, in_batched, args, per_robot):
    """Broadcast unbatched per-robot scalars to ``(axis_size,)``; move the
    batch axis of room arrays to the end."""
    out = []
    for a, b, robot in zip(args, in_batched, per_robot):
        if robot:
            out.append(a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a)))
        else:
            out.append(jnp.moveaxis(a, 0, -1) if b else a)
    return out


@custom_batching.custom_vmap
def ray_distances(x, y, cos_t, sin_t, walls):
    """(8,) distances from the centre ``(x, y)`` along the sensor rays to the
    nearest wall (``NO_HIT`` for none), heading given as cos and sin;
    ``walls`` (2, S, 3).  One robot; vmap-able (robots minor)."""
    return ray_distances_kernel(x, y, cos_t, sin_t, walls)


@ray_distances.def_vmap
def _ray_distances_vmap(axis_size, in_batched, x, y, cos_t, sin_t, walls):
    if any(jnp.ndim(a) > int(b) for a, b in zip((x, y, cos_t, sin_t), in_batched)):
        # Not one robot per lane: fall back to a plain vmap of the kernel.
        axes = [0 if b else None for b in in_batched]
        return jax.vmap(ray_distances_kernel, in_axes=axes)(x, y, cos_t, sin_t, walls), True
    x, y, cos_t, sin_t, walls = _batch_args(axis_size, in_batched, (x, y, cos_t, sin_t, walls), (1, 1, 1, 1, 0))
    return ray_distances_kernel(x, y, cos_t, sin_t, walls).T, True


@custom_batching.custom_vmap
def swept_disc_hits(x0, y0, x1, y1, slope_h, slope_v, inv_len2, walls, corners, radius):
    """() bool, ``swept_disc_hits_kernel`` for one robot; vmap-able (robots
    minor)."""
    return swept_disc_hits_kernel(x0, y0, x1, y1, slope_h, slope_v, inv_len2, walls, corners, radius)


@swept_disc_hits.def_vmap
def _swept_disc_hits_vmap(axis_size, in_batched, *args):
    per_robot = (1, 1, 1, 1, 1, 1, 1, 0, 0, 1)
    if any(jnp.ndim(a) > int(b) for a, b, r in zip(args, in_batched, per_robot) if r):
        axes = [0 if b else None for b in in_batched]
        return jax.vmap(swept_disc_hits_kernel, in_axes=axes)(*args), True
    return swept_disc_hits_kernel(*_batch_args(axis_size, in_batched, args, per_robot)), True


def _disc_vs_walls(a1, b1, walls, r2):
    """``(S,)+B`` bool: the point ``(a1, b1)`` (walls' frame) closer than
    ``r`` to a wall ``a = c, |b - mid| <= half`` (``_chord_vs_walls``'s
    ``near_end``)."""
    c, mid, half = walls[:, 0], walls[:, 1], walls[:, 2]
    s1 = a1 - c
    gap = jnp.maximum(jnp.abs(b1 - mid) - half, 0.0)
    return gap * gap + s1 * s1 < r2


def disc_hits_kernel(x1, y1, walls, radius):
    """Bool, shape B: is the disc of ``radius`` at ``(x1, y1)`` closer than
    ``radius`` to a wall?  simbad's test of the predicted pose alone (the
    wall endpoints are covered: a segment's distance includes its ends)."""
    nb = jnp.ndim(x1)
    walls = _trailing(walls, nb - (walls.ndim - 3))
    r2 = radius * radius
    h = _disc_vs_walls(y1, x1, walls[0], r2)
    v = _disc_vs_walls(x1, y1, walls[1], r2)
    return jnp.any(h, axis=0) | jnp.any(v, axis=0)


@custom_batching.custom_vmap
def disc_hits(x1, y1, walls, radius):
    """() bool, ``disc_hits_kernel`` for one robot; vmap-able (robots minor)."""
    return disc_hits_kernel(x1, y1, walls, radius)


@disc_hits.def_vmap
def _disc_hits_vmap(axis_size, in_batched, *args):
    per_robot = (1, 1, 0, 1)
    if any(jnp.ndim(a) > int(b) for a, b, r in zip(args, in_batched, per_robot) if r):
        axes = [0 if b else None for b in in_batched]
        return jax.vmap(disc_hits_kernel, in_axes=axes)(*args), True
    return disc_hits_kernel(*_batch_args(axis_size, in_batched, args, per_robot)), True


def readings_from_distances(t, radius, sensor_range):
    """Centre distances -> IR readings: from the perimeter, clamped to
    ``[0, sensor_range]`` (docs/design.md)."""
    return jnp.clip(t - radius, 0.0, sensor_range)


def sense_pose(x, y, theta, walls, radius=0.3, sensor_range=1.5):
    """The eight IR readings (8,) f32, metres, order ``SENSOR_NAMES``."""
    sin_t, cos_t = sincos(theta)
    return readings_from_distances(ray_distances(x, y, cos_t, sin_t, walls), radius, sensor_range)
