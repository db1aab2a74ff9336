"""One robot's 50-virtual-second run in ``lax.scan``; batching by ``vmap``.

Paper section IV-B-7 ("each controller ... was allowed to control the robot
for 50 virtual seconds"), equation (8) (fitness, see ``fitness.py``);
docs/design.md (sense, drive, swept-disc collision, visited cells).

A controller is a static callable ``controller(ctrl_state, readings) ->
(2,)``: ``readings`` (8,) f32 metres in the order F, FL, L, BL, B, BR, R, FR,
output ``(v_left, v_right)`` in m/s; ``ctrl_state`` is any pytree.

A step ``k``: (1) if ``sensor_mask[k]`` (always, without a mask) the readings
are measured at the current pose, plus sensor noise drawn now and held with
them; else the previous ones are held (zeros before the first refresh);
(2) the controller's wheel speeds are clipped to ``max_wheel_speed``, then
scaled by the motor noise; (3) the drive predicts the pose, and the step is
taken unless the collision test (``COLLISION_MODES``) blocks it; a blocked
step counts one collision and keeps the pose, heading included.

Noise needs a PRNG ``key``: step ``k`` draws from ``fold_in(key, k)``
(``noise_normals``), independent of the number of steps and of any other
stream; with zero noise levels the run is bit-identical to one without a key.

Non-finite wheel speeds, and moves whose predicted centre is not finite or
lies outside the map's bounding box, are blocked steps (any such move would
cross a wall; the explicit test keeps float32 overflow out of the geometry),
so poses stay finite whatever the controller does.  The scan is
software-pipelined (see ``rollout``); ``rollout_batch`` is the jitted,
vmapped entry point.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from . import fitness as fit
from .cull import cell_ray_distances
from .geometry import (
    chord_terms,
    disc_hits,
    ray_distances,
    readings_from_distances,
    sense_pose,
    sincos,
    swept_disc_hits,
)
from .robot import SimParams, drive
from .rooms import Room, RoomArrays

Controller = Callable[[Any, jnp.ndarray], jnp.ndarray]

# The collision tests:
# - "swept" (default): the disc swept along the straight chord from the
#   current to the predicted centre must keep clear of every wall, so no step
#   can pass through a wall however fast;
# - "predicted": simbad's: only the bounding disc at the predicted pose is
#   tested against the walls (wall cells are solid, like simbad's boxes); a
#   hit drops the whole step (translation and rotation), so a fast robot can
#   jump through a thin wall;
# - "cell": the wording of "Evolving Robotic Neuro-Controllers Using Gene
#   Expression Programming": a collision is an intended move whose centre
#   enters a wall cell (the move is dropped); the disc may overlap walls.
COLLISION_MODES = ("swept", "predicted", "cell")


def _check_collision(collision: str) -> None:
    if collision not in COLLISION_MODES:
        raise ValueError(f"collision must be one of {COLLISION_MODES}, got {collision!r}")


def _step_keys(key, k):
    """The sensor and motor keys of step ``k``: ``fold_in(fold_in(key, k), 0)``
    and ``..., 1)``."""
    step = jax.random.fold_in(key, k)
    return jax.random.fold_in(step, 0), jax.random.fold_in(step, 1)


def _step_normals(key, k):
    """Step ``k``'s standard normals: ``(8,)`` for the sensors (used only if
    the readings refresh at ``k``) and ``(2,)`` for the wheels."""
    sk, mk = _step_keys(key, k)
    return jax.random.normal(sk, (8,), jnp.float32), jax.random.normal(mk, (2,), jnp.float32)


def noise_normals(key, n_steps: int):
    """The standard normals a rollout with ``key`` draws: ``(sensor (n_steps,
    8), motor (n_steps, 2))`` f32, row ``k`` for step ``k`` (for the NumPy
    reference, which takes them as arrays)."""
    return jax.vmap(lambda k: _step_normals(key, k))(jnp.arange(n_steps, dtype=jnp.int32))


class RolloutResult(NamedTuple):
    """What one run scored and why (leading axes added by vmap).

    fitness: f32, equation (8).  covered: int32 wall-adjacent cells visited.
    collisions: int32 blocked steps.  wandering: int32 other free cells
    visited.  stationary: bool, never left the start cell.  final_pose:
    (3,) f32 ``x, y, theta``.  With ``trajectory=True`` also
    ``trajectory`` (n_steps+1, 3) poses (start included),
    ``fitness_trace`` (n_steps+1,) the fitness as if the run ended there, and
    ``collisions_trace`` (n_steps+1,) int32 blocked steps so far; else None.
    """

    fitness: jnp.ndarray
    covered: jnp.ndarray
    collisions: jnp.ndarray
    wandering: jnp.ndarray
    stationary: jnp.ndarray
    final_pose: jnp.ndarray
    trajectory: jnp.ndarray | None = None
    fitness_trace: jnp.ndarray | None = None
    collisions_trace: jnp.ndarray | None = None


class _Pose(NamedTuple):
    x: jnp.ndarray
    y: jnp.ndarray
    theta: jnp.ndarray
    cos_t: jnp.ndarray
    sin_t: jnp.ndarray


class _Move(NamedTuple):
    """A predicted move waiting for its collision test (see ``rollout``)."""

    to: _Pose
    ok: jnp.ndarray  # finite and inside the map's bounding box
    slope_h: jnp.ndarray
    slope_v: jnp.ndarray
    inv_len2: jnp.ndarray


class _Carry(NamedTuple):
    pose: _Pose
    move: _Move
    readings: jnp.ndarray
    visited: jnp.ndarray
    collisions: jnp.ndarray


def _as_arrays(room) -> RoomArrays:
    return room.arrays(None) if isinstance(room, Room) else room


def sense(room, pose, params: SimParams | None = None):
    """The eight IR readings (8,) f32 for ``pose = (x, y, theta)``.

    ``room``: a ``Room`` or ``RoomArrays``; ``params`` supplies the radius
    and range (defaults: 0.3 m, 1.5 m).  Paper Table II / docs/design.md.
    """
    room = _as_arrays(room)
    radius = 0.3 if params is None else params.radius
    sensor_range = 1.5 if params is None else params.sensor_range
    pose = jnp.asarray(pose, jnp.float32)
    return sense_pose(pose[0], pose[1], pose[2], room.walls, jnp.float32(radius), jnp.float32(sensor_range))


def _pose(x, y, theta) -> _Pose:
    sin_t, cos_t = sincos(theta)
    return _Pose(x, y, theta, cos_t, sin_t)


def sense_step(room: RoomArrays, params: SimParams, pose: _Pose, k, refresh=None, previous=None, key=None):
    """Step ``k``'s readings at ``pose`` and its motor normals: ``(readings
    (8,), motor_normals (2,) or None)``.

    The readings refresh when ``refresh`` is None or true, else ``previous``
    is held; with a ``key`` the sensor noise of step ``k`` is added to fresh
    readings (``noise_normals``) and the motor normals are returned, else no
    noise is drawn and they are None."""
    if room.cells is not None and key is None:
        # Per-cell wall lists: the same readings (cull.py); noise is
        # added before the clip, so it needs every distance exact.
        dist = cell_ray_distances(pose.x, pose.y, pose.cos_t, pose.sin_t, room)
    else:
        dist = ray_distances(pose.x, pose.y, pose.cos_t, pose.sin_t, room.walls)
    fresh = readings_from_distances(dist, params.radius, params.sensor_range)
    motor_normals = None
    if key is not None:
        sensor_normals, motor_normals = _step_normals(key, k)
        noisy = jnp.clip(dist - params.radius + params.sensor_noise * sensor_normals, 0.0, params.sensor_range)
        fresh = jnp.where(params.sensor_noise > 0.0, noisy, fresh)
    readings = fresh if refresh is None else jnp.where(refresh, fresh, previous)
    return readings, motor_normals


def predict_move(
    room: RoomArrays, params: SimParams, pose: _Pose, v_left, v_right, motor_normals=None, collision: str = "swept"
) -> _Move:
    """Clip the wheel speeds, apply the motor noise (``motor_normals`` (2,)
    standard normals, or None for none), drive, and prepare the collision
    test."""
    vmax = params.max_wheel_speed
    v_left = jnp.clip(v_left, -vmax, vmax)
    v_right = jnp.clip(v_right, -vmax, vmax)
    if motor_normals is not None:
        noisy = params.motor_noise > 0.0
        v_left = jnp.where(noisy, v_left * (1.0 + params.motor_noise * motor_normals[0]), v_left)
        v_right = jnp.where(noisy, v_right * (1.0 + params.motor_noise * motor_normals[1]), v_right)
    nx, ny, nt = drive(
        pose.x, pose.y, pose.theta, v_left, v_right, params.dt, params.wheel_distance, (pose.sin_t, pose.cos_t)
    )
    rows, cols = room.cell_class.shape[-2:]
    ok = jnp.isfinite(nx) & jnp.isfinite(ny) & jnp.isfinite(nt)
    ok &= (nx >= 0.0) & (nx < cols) & (ny >= 0.0) & (ny < rows)
    # Keep NaNs and far-away points out of the geometry: a move already known
    # to be blocked is tested as a harmless zero chord.
    nx, ny, nt = jnp.where(ok, nx, pose.x), jnp.where(ok, ny, pose.y), jnp.where(ok, nt, pose.theta)
    to = _pose(nx, ny, nt)
    if collision == "swept":
        return _Move(to, ok, *chord_terms(pose.x, pose.y, nx, ny))
    zero = jnp.zeros_like(nx)
    return _Move(to, ok, zero, zero, zero)


def _in_free_cell(room: RoomArrays, x, y):
    """Does ``(x, y)`` (inside the padded grid) lie in a free cell?  A bit-set
    lookup, as for the visited cells: no gather."""
    bit = fit.cell_bit(x, y, room.grid_cols, room.adjacent_bits.shape[-1])
    return jnp.any((bit & (room.adjacent_bits | room.free_bits)) != 0)


def settle_move(room: RoomArrays, params: SimParams, pose: _Pose, move: _Move, collision: str = "swept"):
    """``(new_pose, blocked)``: take the move unless it is blocked (the
    ``collision`` test, see ``COLLISION_MODES``)."""
    if collision == "swept":
        hit = swept_disc_hits(
            pose.x,
            pose.y,
            move.to.x,
            move.to.y,
            move.slope_h,
            move.slope_v,
            move.inv_len2,
            room.walls,
            room.corners,
            params.radius,
        )
    elif collision == "predicted":
        # Wall cells are solid (simbad's boxes): a centre inside a thick wall
        # is far from every boundary segment but still a collision.
        hit = disc_hits(move.to.x, move.to.y, room.walls, params.radius) | ~_in_free_cell(room, move.to.x, move.to.y)
    elif collision == "cell":
        hit = ~_in_free_cell(room, move.to.x, move.to.y)
    else:
        _check_collision(collision)
    blocked = hit | ~move.ok
    new = _Pose(*(jnp.where(blocked, a, b) for a, b in zip(pose, move.to)))
    return new, blocked


def step_robot(room: RoomArrays, params: SimParams, x, y, theta, v_left, v_right, collision: str = "swept"):
    """One drive step with the collision rule: ``(x1, y1, theta1, blocked)``.

    ``collision`` (static): ``"swept"``, ``"predicted"`` or ``"cell"`` (see
    ``COLLISION_MODES``).  No motor noise."""
    _check_collision(collision)
    room = _as_arrays(room)
    pose = _pose(x, y, theta)
    move = predict_move(room, params, pose, v_left, v_right, collision=collision)
    new, blocked = settle_move(room, params, pose, move, collision)
    return new.x, new.y, new.theta, blocked


def rollout(
    controller: Controller,
    ctrl_state,
    room: RoomArrays,
    params: SimParams,
    n_steps: int = 1000,
    trajectory: bool = False,
    unroll: int = 1,
    *,
    sensor_mask=None,
    key=None,
    collision: str = "swept",
) -> RolloutResult:
    """Run ONE robot for ``n_steps`` steps from the room's start pose.

    Traceable (jit it, or use ``rollout_batch``); ``controller``,
    ``n_steps``, ``trajectory``, ``unroll`` (``lax.scan``'s) and
    ``collision`` are static.  See the module docstring for the step and
    ``RolloutResult`` for output.

    ``sensor_mask``: None (refresh every step) or a traced bool array of
    shape ``(n_steps,)`` or ``(n_steps + 1,)`` (the last entry unused),
    ``True`` where the readings refresh (``schedule.sensor_schedule``); its
    values are traced, so one compile serves every schedule.  ``key``: None
    (no noise drawn, whatever the noise levels) or a PRNG key for
    ``SimParams.sensor_noise`` and ``motor_noise``; the draws are made
    whenever a key is given, and they are a large part of a step's cost, so
    noise-free callers pass none.  ``collision``:
    ``"swept"``, ``"predicted"`` or ``"cell"``.

    The scan is software-pipelined: iteration ``k`` settles move ``k-1``
    (collision test, commit, visited cell), then senses, asks the controller
    and predicts move ``k``, which the next iteration settles; ``n_steps + 1``
    iterations in all, the last one's prediction unused.  Same arithmetic as
    the plain order, but the two big loops (rays x walls, chord x walls) read
    only loop-carried arrays, so XLA cannot fuse the trigonometry and the
    controller into them and recompute them per wall (docs/performance.md,
    ``python -m benchmarks.sim_bench``).
    """
    _check_collision(collision)
    room = _as_arrays(room)
    xs = (jnp.arange(n_steps + 1, dtype=jnp.int32), _refresh_flags(sensor_mask, n_steps))
    body = _step_fn(controller, ctrl_state, room, params, key, collision, trajectory)
    final, trace = jax.lax.scan(body, _initial_carry(room), xs, unroll=unroll)
    return _result(final, trace, room, params)


def _refresh_flags(sensor_mask, n_steps: int):
    """The scan's per-iteration refresh flags, ``(n_steps + 1,)`` bool, or
    None (refresh every step)."""
    if sensor_mask is None:
        return None
    sensor_mask = jnp.asarray(sensor_mask)
    if sensor_mask.shape not in ((n_steps,), (n_steps + 1,)):
        raise ValueError(
            f"sensor_mask must have shape ({n_steps},) or ({n_steps + 1},) for n_steps={n_steps}, "
            f"got {sensor_mask.shape}"
        )
    sensor_mask = sensor_mask.astype(bool)
    if sensor_mask.shape[0] == n_steps:
        sensor_mask = jnp.concatenate([sensor_mask, jnp.zeros(1, bool)])
    return sensor_mask


def _step_fn(controller, ctrl_state, room: RoomArrays, params: SimParams, key, collision: str, trajectory: bool):
    """The scan's body: settle the pending move, then sense, control and
    predict the next (see ``rollout``); with ``trajectory`` it also emits
    the pose, the fitness so far and the collisions so far."""
    cols = room.grid_cols
    n_words = room.adjacent_bits.shape[-1]

    def body(carry: _Carry, x):
        k, refresh = x
        pose, blocked = settle_move(room, params, carry.pose, carry.move, collision)
        blocked &= k > 0  # iteration 0 settles no move
        visited = carry.visited | fit.cell_bit(pose.x, pose.y, cols, n_words)
        collisions = carry.collisions + blocked.astype(jnp.int32)

        readings, motor_normals = sense_step(room, params, pose, k, refresh, carry.readings, key)
        wheels = controller(ctrl_state, readings)
        move = predict_move(room, params, pose, wheels[0], wheels[1], motor_normals, collision)

        new = _Carry(pose, move, readings, visited, collisions)
        if not trajectory:
            return new, None
        covered, wandering, stationary = fit.cell_counts(visited, room)
        f = fit.fitness(covered, collisions, wandering, stationary, params)
        return new, (jnp.stack([pose.x, pose.y, pose.theta]), f, collisions)

    return body


def _initial_carry(room: RoomArrays) -> _Carry:
    """At the start pose, a pending move that stays there (iteration 0
    settles it without counting it), no readings, nothing visited."""
    start = _pose(room.start[0], room.start[1], room.start[2])
    zero = jnp.zeros((), jnp.float32)
    return _Carry(
        start,
        _Move(start, jnp.ones((), bool), zero, zero, zero),
        jnp.zeros(8, jnp.float32),
        jnp.zeros(room.adjacent_bits.shape[-1], jnp.uint32),
        jnp.zeros((), jnp.int32),
    )


def _result(final: _Carry, trace, room: RoomArrays, params: SimParams) -> RolloutResult:
    """The run's score from its last carry, and the traces if it made any."""
    covered, wandering, stationary = fit.cell_counts(final.visited, room)
    f = fit.fitness(covered, final.collisions, wandering, stationary, params)
    out = RolloutResult(
        fitness=f,
        covered=covered,
        collisions=final.collisions,
        wandering=wandering,
        stationary=stationary,
        final_pose=jnp.stack([final.pose.x, final.pose.y, final.pose.theta]),
    )
    if trace is not None:
        poses, f_trace, c_trace = trace
        out = out._replace(trajectory=poses, fitness_trace=f_trace, collisions_trace=c_trace)
    return out


@functools.partial(
    jax.jit, static_argnames=("controller", "n_steps", "trajectory", "room_axis", "params_axis", "unroll", "collision")
)
def rollout_batch(
    controller: Controller,
    ctrl_states,
    room: RoomArrays,
    params: SimParams,
    n_steps: int = 1000,
    trajectory: bool = False,
    room_axis: int | None = None,
    params_axis: int | None = None,
    unroll: int = 1,
    *,
    sensor_mask=None,
    key=None,
    collision: str = "swept",
) -> RolloutResult:
    """``rollout`` vmapped over the leading axis of ``ctrl_states`` (and of
    ``room``/``params`` when ``room_axis``/``params_axis`` is 0), jitted.

    ``controller`` is static: pass the same function object each time (a
    fresh ``functools.partial`` or lambda recompiles).  ``sensor_mask`` is
    shared by the batch; ``key`` is one PRNG key, robot ``i`` running with
    ``fold_in(key, i)``.  Nest further vmaps (rooms x controllers) by
    vmapping ``rollout`` yourself.
    """
    run = functools.partial(
        rollout, controller, n_steps=n_steps, trajectory=trajectory, unroll=unroll, collision=collision
    )
    if key is None:
        return jax.vmap(lambda c, r, p: run(c, r, p, sensor_mask=sensor_mask), in_axes=(0, room_axis, params_axis))(
            ctrl_states, room, params
        )
    n = jax.tree.leaves(ctrl_states)[0].shape[0]
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n, dtype=jnp.int32))
    return jax.vmap(
        lambda c, r, p, k: run(c, r, p, sensor_mask=sensor_mask, key=k), in_axes=(0, room_axis, params_axis, 0)
    )(ctrl_states, room, params, keys)
