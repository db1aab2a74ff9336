"""A plain NumPy float64 reference of the same robot model, one step at a time.

The independent truth for the tests and the baseline of the benchmark:
written for clarity, not speed, sharing no code with the JAX simulator.
Implements paper section IV-A / Table II (sensors), equation (8) (fitness)
and docs/design.md (simbad's drive in stable form, swept-disc
collision, visited cells) exactly as ``simulate.py`` documents them,
including its order within a step (refresh, control, move), the sensor
refresh mask, the three collision tests and the noise model (the standard
normals are passed in as arrays, e.g. ``simulate.noise_normals``).

``ReferenceParams`` is deliberately an independent copy of
``robot.DEFAULTS`` (a test asserts they agree).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from .rooms import Room

SENSOR_ANGLES = [k * math.pi / 4 for k in range(8)]  # F, FL, L, BL, B, BR, R, FR


@dataclasses.dataclass
class ReferenceParams:
    """docs/design.md's figures (see ``robot.SimParams`` for meanings)."""

    dt: float = 0.05
    radius: float = 0.3
    wheel_distance: float = 0.3
    sensor_range: float = 1.5
    collision_penalty: float = 5.0
    wander_penalty: float = 1000.0
    stationary_penalty: float = 1000.0
    max_wheel_speed: float = math.inf
    sensor_noise: float = 0.0
    motor_noise: float = 0.0


COLLISION_MODES = ("swept", "predicted", "cell")


@dataclasses.dataclass
class ReferenceResult:
    fitness: float
    covered: int
    collisions: int
    wandering: int
    stationary: bool
    trajectory: np.ndarray  # (n_steps+1, 3)
    fitness_trace: np.ndarray  # (n_steps+1,)
    collisions_trace: np.ndarray  # (n_steps+1,)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def ray_distance(px, py, angle, segments) -> float:
    """Distance from (px, py) along the ray at ``angle`` to the nearest
    segment, ``inf`` when it meets none."""
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    for x1, y1, x2, y2 in segments:
        ex, ey = x2 - x1, y2 - y1
        denom = _cross(dx, dy, ex, ey)
        if denom == 0.0:
            continue  # parallel: a valid robot never sits on a wall's line
        wx, wy = x1 - px, y1 - py
        t = _cross(wx, wy, ex, ey) / denom
        s = _cross(wx, wy, dx, dy) / denom
        if t >= 0.0 and 0.0 <= s <= 1.0:
            best = min(best, t)
    return best


def sense(room: Room, pose, params: ReferenceParams | None = None) -> np.ndarray:
    """(8,) readings F, FL, L, BL, B, BR, R, FR: perimeter-to-wall distance,
    clamped to [0, range]."""
    p = params or ReferenceParams()
    x, y, theta = pose
    out = np.empty(8)
    for k, a in enumerate(SENSOR_ANGLES):
        d = ray_distance(x, y, theta + a, room.segments) - p.radius
        out[k] = min(max(d, 0.0), p.sensor_range)
    return out


def point_segment_distance(px, py, ax, ay, bx, by) -> float:
    ex, ey = bx - ax, by - ay
    len2 = ex * ex + ey * ey
    s = 0.0 if len2 == 0.0 else ((px - ax) * ex + (py - ay) * ey) / len2
    s = min(max(s, 0.0), 1.0)
    return math.hypot(ax + s * ex - px, ay + s * ey - py)


def segments_cross(p0, p1, a, b) -> bool:
    """Proper crossing (each segment's endpoints strictly on opposite sides
    of the other)."""
    d = (p1[0] - p0[0], p1[1] - p0[1])
    e = (b[0] - a[0], b[1] - a[1])
    o_a = _cross(d[0], d[1], a[0] - p0[0], a[1] - p0[1])
    o_b = _cross(d[0], d[1], b[0] - p0[0], b[1] - p0[1])
    o_0 = _cross(e[0], e[1], p0[0] - a[0], p0[1] - a[1])
    o_1 = _cross(e[0], e[1], p1[0] - a[0], p1[1] - a[1])
    return o_a * o_b < 0.0 and o_0 * o_1 < 0.0


def segment_segment_distance(p0, p1, a, b) -> float:
    if segments_cross(p0, p1, a, b):
        return 0.0
    return min(
        point_segment_distance(*p0, *a, *b),
        point_segment_distance(*p1, *a, *b),
        point_segment_distance(*a, *p0, *p1),
        point_segment_distance(*b, *p0, *p1),
    )


def disc_clear(room: Room, x, y, radius) -> bool:
    """True when the disc at (x, y) keeps at least ``radius`` from every wall."""
    return all(point_segment_distance(x, y, *s) >= radius for s in room.segments)


def predict(pose, v_left, v_right, params: ReferenceParams):
    """simbad's differential drive (docs/design.md), body-frame
    displacement ``dx = v dt sin(phi)/phi``, ``dy = v dt (1 - cos phi)/phi``."""
    x, y, theta = pose
    v = (v_left + v_right) / 2.0
    phi = (v_right - v_left) / params.wheel_distance * params.dt
    if abs(phi) < 1e-6:
        bx, by = v * params.dt * (1.0 - phi * phi / 6.0), v * params.dt * phi / 2.0
    else:
        bx = v * params.dt * math.sin(phi) / phi
        by = v * params.dt * (1.0 - math.cos(phi)) / phi
    nx = x + bx * math.cos(theta) - by * math.sin(theta)
    ny = y + bx * math.sin(theta) + by * math.cos(theta)
    nt = theta + phi
    nt = nt - 2.0 * math.pi * round(nt / (2.0 * math.pi))
    return nx, ny, nt


def in_free_cell(room: Room, x, y) -> bool:
    """True when (x, y) lies inside the map in a free cell."""
    n_rows, n_cols = room.shape
    if not (0.0 <= x < n_cols and 0.0 <= y < n_rows):
        return False
    return bool(room.free[room.cell_of(x, y)])


def step(room: Room, pose, v_left, v_right, params: ReferenceParams, collision: str = "swept", motor_normals=None):
    """One step with the collision rule: ``(new_pose, blocked)``.

    ``collision``: ``"swept"`` (the disc swept along the chord),
    ``"predicted"`` (simbad's: the disc at the predicted pose only, wall
    cells solid) or ``"cell"`` (the predicted centre in a wall cell).  A
    predicted centre outside the map blocks the step in every mode.
    ``motor_normals``: two standard normals for the motor noise (after the
    clip), or None."""
    if collision not in COLLISION_MODES:
        raise ValueError(f"collision must be one of {COLLISION_MODES}, got {collision!r}")
    v_left = min(max(v_left, -params.max_wheel_speed), params.max_wheel_speed)
    v_right = min(max(v_right, -params.max_wheel_speed), params.max_wheel_speed)
    if motor_normals is not None and params.motor_noise > 0.0:
        v_left *= 1.0 + params.motor_noise * float(motor_normals[0])
        v_right *= 1.0 + params.motor_noise * float(motor_normals[1])
    if not (math.isfinite(v_left) and math.isfinite(v_right)):
        return tuple(pose), True
    nx, ny, nt = predict(pose, v_left, v_right, params)
    n_rows, n_cols = room.shape
    if not (math.isfinite(nx) and math.isfinite(ny) and 0.0 <= nx < n_cols and 0.0 <= ny < n_rows):
        return tuple(pose), True
    if collision == "cell":
        return ((nx, ny, nt), False) if in_free_cell(room, nx, ny) else (tuple(pose), True)
    if collision == "predicted":
        clear = in_free_cell(room, nx, ny) and disc_clear(room, nx, ny, params.radius)
        return ((nx, ny, nt), False) if clear else (tuple(pose), True)
    p0, p1 = (pose[0], pose[1]), (nx, ny)
    for x1, y1, x2, y2 in room.segments:
        if segment_segment_distance(p0, p1, (x1, y1), (x2, y2)) < params.radius:
            return tuple(pose), True
    return (nx, ny, nt), False


def run(
    room: Room,
    controller: Callable[[np.ndarray], tuple[float, float]],
    n_steps: int = 1000,
    params: ReferenceParams | None = None,
    *,
    sensor_mask=None,
    collision: str = "swept",
    sensor_normals=None,
    motor_normals=None,
) -> ReferenceResult:
    """One robot for ``n_steps`` steps; ``controller(readings) -> (vl, vr)``.

    Per step ``k``: refresh the readings if ``sensor_mask[k]`` (every step
    without a mask; zeros before the first refresh), adding
    ``sensor_noise * sensor_normals[k]`` before the clip to ``[0, range]``;
    ask the controller; clip the speeds, scale them by ``1 + motor_noise *
    motor_normals[k]``; move unless blocked (``collision``, see ``step``).
    The normals are ``(n_steps, 8)`` and ``(n_steps, 2)`` arrays, or None
    for no noise.  Fitness per equation (8) from the set of visited cells
    (docs/design.md)."""
    p = params or ReferenceParams()
    if sensor_mask is not None and len(sensor_mask) < n_steps:
        raise ValueError(f"sensor_mask has {len(sensor_mask)} entries, fewer than n_steps={n_steps}")
    pose = tuple(float(v) for v in room.start)
    visited = {room.cell_of(pose[0], pose[1])}
    collisions = 0
    readings = np.zeros(8)
    poses, fits, colls = [pose], [], []

    def score():
        covered = sum(1 for c in visited if room.wall_adjacent[c])
        wandering = len(visited) - covered
        stationary = len(visited) == 1
        f = covered - p.collision_penalty * collisions - p.wander_penalty * wandering
        f -= p.stationary_penalty * stationary
        return f, covered, wandering, stationary

    fits.append(score()[0])
    colls.append(0)
    for k in range(n_steps):
        if sensor_mask is None or sensor_mask[k]:
            readings = sense(room, pose, p)
            if sensor_normals is not None and p.sensor_noise > 0.0:
                x, y, theta = pose
                for i, a in enumerate(SENSOR_ANGLES):
                    d = ray_distance(x, y, theta + a, room.segments) - p.radius
                    d += p.sensor_noise * float(sensor_normals[k][i])
                    readings[i] = min(max(d, 0.0), p.sensor_range)
        v_left, v_right = controller(readings.copy())
        pose, blocked = step(
            room, pose, float(v_left), float(v_right), p, collision, None if motor_normals is None else motor_normals[k]
        )
        collisions += int(blocked)
        visited.add(room.cell_of(pose[0], pose[1]))
        poses.append(pose)
        fits.append(score()[0])
        colls.append(collisions)
    f, covered, wandering, stationary = score()
    return ReferenceResult(
        fitness=f,
        covered=covered,
        collisions=collisions,
        wandering=wandering,
        stationary=stationary,
        trajectory=np.array(poses),
        fitness_trace=np.array(fits),
        collisions_trace=np.array(colls),
    )
