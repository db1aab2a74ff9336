"""The three collision tests ("swept", "predicted", "cell") in JAX against the
float64 reference, step by step and over whole runs, and the thin-wall jump
that only the swept disc blocks."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import COLLISION_MODES, reference, rollout, room_from_map, sim_params, step_robot

from ._helpers import (
    RANDOM_GRID,
    RANDOM_MAX_SEGMENTS,
    builtin,
    random_rooms,
    random_valid_poses,
    tanh_linear,
    tanh_linear_numpy,
)

LAYOUT = dict(max_segments=16, grid_shape=(21, 21))
PARAMS = sim_params()
REF = reference.ReferenceParams()


@functools.lru_cache(maxsize=None)
def step_fn(mode):
    def one(room, params, pose, wheels):
        return step_robot(room, params, pose[0], pose[1], pose[2], wheels[0], wheels[1], collision=mode)

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)))


@functools.lru_cache(maxsize=None)
def run_fn(mode, n_steps):
    one = lambda w, room, p: rollout(tanh_linear, w, room, p, n_steps, True, collision=mode)  # noqa: E731
    return jax.jit(jax.vmap(one, in_axes=(0, None, None)))


def borderline(room, pose, vl, vr, mode):
    """Cases where float32 and float64 may fairly disagree: the predicted disc
    within 1e-4 of touching, or the predicted centre within 1e-4 of a cell
    boundary."""
    nx, ny, _ = reference.predict(pose, vl, vr, REF)
    if mode == "predicted":
        d = min(reference.point_segment_distance(nx, ny, *s) for s in room.segments)
        if abs(d - REF.radius) < 1e-4:
            return True
    return min(abs(nx - round(nx)), abs(ny - round(ny))) < 1e-4


@pytest.mark.parametrize("mode", ["predicted", "cell"])
def test_single_steps_match_reference(mode):
    rng = np.random.default_rng(7)
    rooms = [(builtin("env1"), LAYOUT), (builtin("env2"), LAYOUT)]
    rooms += [(r, dict(max_segments=RANDOM_MAX_SEGMENTS, grid_shape=RANDOM_GRID)) for r in random_rooms(4, seed=3)]
    fn = step_fn(mode)
    n_blocked = n_taken = 0
    for room, layout in rooms:
        poses = random_valid_poses(room, 256, rng)
        # Up to 30 m/s: steps up to 1.5 m, enough to jump thin walls.
        wheels = rng.uniform(-30.0, 30.0, size=(256, 2))
        wheels[::2, 1] = wheels[::2, 0]  # half of them straight
        out = fn(room.arrays(**layout), PARAMS, jnp.asarray(poses, jnp.float32), jnp.asarray(wheels, jnp.float32))
        x, y, t, blocked = (np.asarray(a) for a in out)
        for i in range(len(poses)):
            pose = tuple(poses[i])
            vl, vr = float(np.float32(wheels[i, 0])), float(np.float32(wheels[i, 1]))
            if borderline(room, pose, vl, vr, mode):
                continue
            (rx, ry, rt), rb = reference.step(room, pose, vl, vr, REF, collision=mode)
            assert bool(blocked[i]) == rb, (room.name, i, pose, vl, vr)
            np.testing.assert_allclose([x[i], y[i]], [rx, ry], atol=2e-4)
            assert abs((t[i] - rt + np.pi) % (2 * np.pi) - np.pi) < 2e-4
            n_blocked += rb
            n_taken += not rb
    assert n_blocked > 100 and n_taken > 100


@pytest.mark.parametrize("mode", COLLISION_MODES)
@pytest.mark.parametrize("name", ["env1", "env2"])
def test_runs_match_reference(mode, name):
    room = builtin(name)
    rng = np.random.default_rng(11 + len(name))
    w = 3.0 * rng.normal(0.0, 1.0, size=(8, 2, 9)).astype(np.float32)
    w[:, :, 8] += 1.5  # fast and mostly forward: many collisions
    got = run_fn(mode, 50)(jnp.asarray(w), room.arrays(**LAYOUT), PARAMS)
    collided = 0
    for i in range(len(w)):
        ref = reference.run(room, tanh_linear_numpy(w[i]), 50, collision=mode)
        np.testing.assert_allclose(np.asarray(got.trajectory[i]), ref.trajectory, atol=1e-3)
        np.testing.assert_array_equal(np.asarray(got.collisions_trace[i]), ref.collisions_trace)
        np.testing.assert_array_equal(np.asarray(got.fitness_trace[i]), ref.fitness_trace)
        collided += ref.collisions > 0
    assert collided > 0


ENV2 = builtin("env2")


@pytest.mark.parametrize("y", [1.5, 2.5])
@pytest.mark.parametrize("mode, taken", [("swept", False), ("predicted", True), ("cell", True)])
def test_two_metre_jump_across_the_south_protrusion(mode, taken, y):
    # env2's south protrusion fills x in [6, 7], y in [1, 3]; 40 m/s for one
    # 0.05 s step is a 2 m jump from x = 5.55 to 7.55, a free cell whose disc
    # is clear: only the swept disc sees the wall in between.
    x0, v = 5.55, 2.0 / float(PARAMS.dt)
    fn = step_fn(mode)
    x, yy, t, blocked = fn(
        ENV2.arrays(**LAYOUT), PARAMS, jnp.asarray([[x0, y, 0.0]], jnp.float32), jnp.asarray([[v, v]], jnp.float32)
    )
    assert bool(blocked[0]) is (not taken)
    want_x = x0 + 2.0 if taken else x0
    assert (float(x[0]), float(yy[0]), float(t[0])) == pytest.approx((want_x, y, 0.0), abs=1e-4)
    (rx, ry, _), rb = reference.step(ENV2, (x0, y, 0.0), v, v, REF, collision=mode)
    assert rb is (not taken) and rx == pytest.approx(want_x)


THICK = room_from_map(
    """
##########
#........#
#....###.#
#>...###.#
#....###.#
#........#
##########
"""
)


@pytest.mark.parametrize(
    "target, want",
    [
        # Into the middle of the 3 x 3 block: far from every wall segment, but
        # inside a wall cell, so blocked in every mode.
        ((6.5, 3.5), dict(swept=True, predicted=True, cell=True)),
        # To 0.1 m from the block's west face: the disc overlaps the wall, the
        # centre stays in a free cell.
        ((4.9, 3.5), dict(swept=True, predicted=True, cell=False)),
        # Clear of everything.
        ((4.5, 3.5), dict(swept=False, predicted=False, cell=False)),
    ],
)
def test_thick_walls_and_overlaps(target, want):
    x0, y0 = 1.5, 3.5
    v = (target[0] - x0) / float(PARAMS.dt)
    for mode in COLLISION_MODES:
        pose, wheels = jnp.asarray([[x0, y0, 0.0]], jnp.float32), jnp.asarray([[v, v]], jnp.float32)
        _, _, _, blocked = step_fn(mode)(THICK.arrays(**LAYOUT), PARAMS, pose, wheels)
        _, rb = reference.step(THICK, (x0, y0, 0.0), v, v, REF, collision=mode)
        assert bool(blocked[0]) == rb == want[mode], mode


def test_unknown_collision_mode_raises():
    with pytest.raises(ValueError, match="collision"):
        step_robot(ENV2.arrays(), PARAMS, 5.5, 1.5, 0.0, 1.0, 1.0, collision="sphere")
    with pytest.raises(ValueError, match="collision"):
        rollout(tanh_linear, jnp.zeros((2, 9)), ENV2.arrays(), PARAMS, 5, collision="sphere")
    with pytest.raises(ValueError, match="collision"):
        reference.step(ENV2, (5.5, 1.5, 0.0), 1.0, 1.0, REF, collision="sphere")
