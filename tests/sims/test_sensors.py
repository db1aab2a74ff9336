"""IR sensors (paper Table II, docs/design.md): hand-computed geometry and
agreement with the float64 NumPy reference to 1e-4 m."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import SENSOR_NAMES, reference, room_from_map, sense, sim_params

from ._helpers import RANDOM_GRID, RANDOM_MAX_SEGMENTS, batched_sense, builtin, random_rooms, random_valid_poses

R, RANGE = 0.3, 1.5
BOX = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 9 + ["#" + ">" + "." * 9 + "#", "#" * 12])  # free x, y in [1, 11]


@pytest.fixture(scope="module")
def box():
    return room_from_map(BOX)


def read(room, x, y, theta):
    return np.asarray(jax.jit(sense)(room.arrays(None), jnp.array([x, y, theta], jnp.float32)))


def test_sensor_order_and_range():
    assert SENSOR_NAMES == ("F", "FL", "L", "BL", "B", "BR", "R", "FR")


def test_facing_a_wall_at_known_distances(box):
    # Facing east at distance d from the east wall x = 11: F reads d - r.
    for d in (0.31, 0.5, 1.0, 1.79):
        r = read(box, 11.0 - d, 6.0, 0.0)
        assert r[0] == pytest.approx(d - R, abs=1e-5)
        # Sideways walls are 5 m away: out of range.
        assert r[2] == pytest.approx(RANGE) and r[6] == pytest.approx(RANGE)
    # Beyond range: 1.8 m or more from the perimeter reads exactly 1.5.
    assert read(box, 11.0 - 2.5, 6.0, 0.0)[0] == RANGE
    # Heading north, the wall on the right (R, at 3pi/2) is the east wall.
    r = read(box, 10.4, 6.0, math.pi / 2)
    assert r[6] == pytest.approx(0.6 - R, abs=1e-5) and r[2] == pytest.approx(RANGE)


def test_diagonal_rays_and_corners(box):
    # In the south-west corner at (1.5, 1.5) heading east: the BR ray
    # (5pi/4) points into the corner point (1, 1).
    r = read(box, 1.5, 1.5, 0.0)
    assert r[4] == pytest.approx(0.5 - R, abs=1e-5)  # B: west wall
    assert r[6] == pytest.approx(0.5 - R, abs=1e-5)  # R: south wall
    assert r[5] == pytest.approx(0.5 * math.sqrt(2) - R, abs=1e-5)  # BR: the corner point itself
    # FR at 7pi/4 from (2, 1.5): hits the south wall y = 1 after 0.5*sqrt(2).
    r = read(box, 2.0, 1.5, 0.0)
    assert r[7] == pytest.approx(0.5 * math.sqrt(2) - R, abs=1e-5)
    # Turning left by pi/2 makes sensor k look where sensor k+2 looked.
    a, b = read(box, 1.5, 1.5, 0.0), read(box, 1.5, 1.5, math.pi / 2)
    np.testing.assert_allclose(np.roll(a, -2), b, atol=1e-5)


def test_rays_parallel_to_a_wall(box):
    # Driving along the south wall at 0.4 m: F and B run parallel to it and
    # must see only the far walls.
    r = read(box, 6.0, 1.4, 0.0)
    assert r[0] == pytest.approx(RANGE) and r[4] == pytest.approx(RANGE)
    assert r[6] == pytest.approx(0.4 - R, abs=1e-5)
    # Centre exactly on the line of a protrusion's top edge (env2, y = 3),
    # looking along it towards the protrusion at x = 6: hits its west face.
    env2 = builtin("env2")
    r = read(env2, 4.8, 3.0, 0.0)
    assert r[0] == pytest.approx(6.0 - 4.8 - R, abs=1e-5)


def test_padding_never_changes_readings():
    env2 = builtin("env2")
    poses = jnp.asarray(random_valid_poses(env2, 200, np.random.default_rng(1)), jnp.float32)
    f = batched_sense()
    p = sim_params()
    np.testing.assert_array_equal(
        np.asarray(f(env2.arrays(None), poses, p)), np.asarray(f(env2.arrays(64, grid_shape=(30, 30)), poses, p))
    )


def _compare_with_reference(room, arrays, poses):
    got = np.asarray(batched_sense()(arrays, jnp.asarray(poses, jnp.float32), sim_params()))
    want = np.array([reference.sense(room, p) for p in poses])
    bad = np.argwhere(np.abs(got - want) > 1e-4)
    # A ray grazing a protruding corner is discontinuous there: float32 and
    # float64 may fall on either side.  Accept a mismatch only where the
    # reference itself jumps under a 1e-5 rad turn, and only rarely.
    grazing = 0
    for i, k in bad:
        lo = reference.sense(room, poses[i] + [0, 0, -1e-5])[k]
        hi = reference.sense(room, poses[i] + [0, 0, 1e-5])[k]
        assert abs(hi - lo) > 1e-3, (room.name, poses[i], k, got[i, k], want[i, k])
        grazing += 1
    assert grazing <= max(1, len(poses) // 1000)
    return got


@pytest.mark.parametrize("name", ["env1", "env2"])
def test_matches_reference_in_builtin_rooms(name):
    room = builtin(name)
    poses = random_valid_poses(room, 2000, np.random.default_rng(7))
    got = _compare_with_reference(room, room.arrays(RANDOM_MAX_SEGMENTS, grid_shape=(21, 21)), poses)
    assert got.min() >= 0.0 and got.max() <= RANGE
    # Some readings are in range, some out.
    assert (got < RANGE).mean() > 0.05 and (got == RANGE).mean() > 0.5


def test_matches_reference_in_random_rooms():
    rooms = random_rooms(12, seed=11)
    rng = np.random.default_rng(12)
    for room in rooms:
        poses = random_valid_poses(room, 250, rng)
        _compare_with_reference(room, room.arrays(RANDOM_MAX_SEGMENTS, grid_shape=RANDOM_GRID), poses)


def test_single_robot_path_matches_vmapped():
    # Without vmap the kernel runs with scalar inputs (no custom batching).
    env2 = builtin("env2")
    poses = random_valid_poses(env2, 5, np.random.default_rng(3))
    arrays = env2.arrays(RANDOM_MAX_SEGMENTS, grid_shape=(21, 21))
    batched = np.asarray(batched_sense()(arrays, jnp.asarray(poses, jnp.float32), sim_params()))
    single = np.array([read(env2, *p) for p in poses])
    np.testing.assert_allclose(single, batched, atol=1e-5)
    np.testing.assert_allclose(single, [reference.sense(env2, p) for p in poses], atol=1e-4)
    # Room (not arrays) input works too.
    np.testing.assert_allclose(np.asarray(sense(env2, jnp.asarray(poses[0], jnp.float32))), single[0], atol=1e-5)
