"""Kinematics (simbad's differential drive, docs/design.md), the
swept-disc collision rule, non-finite speeds, and SimParams validation."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import SimParamsError, drive, reference, sim_params
from sims.wallfollow.geometry import sincos

from ._helpers import RANDOM_GRID, RANDOM_MAX_SEGMENTS, batched_step, builtin, random_rooms, random_valid_poses

DT, L = 0.05, 0.3


def simbad_drive(x, y, theta, vl, vr, dt=DT, l=L):  # noqa: E741
    """simbad's own (unstable) form: R = l (vl+vr) / (2 (vr-vl))."""
    if abs(vl - vr) < 1e-3:
        dx, dy, dth = vl * dt, 0.0, 0.0
    else:
        omega = (vr - vl) / l
        rad = l * (vl + vr) / (2 * (vr - vl))
        dx, dy, dth = rad * math.sin(omega * dt), rad * (1 - math.cos(omega * dt)), omega * dt
    return (
        x + dx * math.cos(theta) - dy * math.sin(theta),
        y + dx * math.sin(theta) + dy * math.cos(theta),
        theta + dth,
    )


jdrive = jax.jit(drive)


def test_sincos_accuracy():
    x = np.concatenate([np.linspace(-40, 40, 200001), [0.0, 1e-8, -1e-8, math.pi, -math.pi, 1e4]]).astype(np.float32)
    s, c = jax.jit(sincos)(x)
    np.testing.assert_allclose(np.asarray(s), np.sin(x.astype(np.float64)), atol=2e-7)
    np.testing.assert_allclose(np.asarray(c), np.cos(x.astype(np.float64)), atol=2e-7)


@pytest.mark.parametrize("vl, vr", [(1.0, 2.0), (-2.0, 2.0), (2.0, -1.5), (0.5, 0.7), (-1.0, -0.3), (1.0, 1.0)])
def test_drive_matches_simbad_and_reference(vl, vr):
    for theta in (0.0, 0.7, -2.5):
        got = np.asarray(jdrive(5.0, 6.0, theta, vl, vr, DT, L))
        want = simbad_drive(5.0, 6.0, theta, vl, vr)
        want = (want[0], want[1], (want[2] + math.pi) % (2 * math.pi) - math.pi)
        np.testing.assert_allclose(got, want, atol=2e-6)
        ref = reference.predict((5.0, 6.0, theta), vl, vr, reference.ReferenceParams())
        np.testing.assert_allclose(got, ref, atol=2e-6)


def test_drive_is_continuous_near_straight_motion():
    # The series branch (|phi/2| < 1e-3) meets the closed form smoothly, and
    # the float32 result stays close to float64 where simbad's form cancels.
    for dv in (0.0, 1e-7, 1e-5, 1e-4, 1.2e-2, 1.3e-2, 0.1):
        got = np.asarray(jdrive(3.0, 4.0, 0.3, 1.0, 1.0 + dv, DT, L))
        want = reference.predict((3.0, 4.0, 0.3), 1.0, 1.0 + dv, reference.ReferenceParams())
        np.testing.assert_allclose(got, want, atol=1e-6)


def test_wheel_distance_is_a_parameter():
    got = np.asarray(jdrive(0.0, 0.0, 0.0, -1.0, 1.0, DT, 0.5))
    assert got[2] == pytest.approx(2.0 / 0.5 * DT, rel=1e-6)


def step(room, poses, wheels, params=None, arrays=None):
    arrays = room.arrays(RANDOM_MAX_SEGMENTS, grid_shape=(21, 21)) if arrays is None else arrays
    out = batched_step()(
        arrays, params or sim_params(), jnp.asarray(poses, jnp.float32), jnp.asarray(wheels, jnp.float32)
    )
    return np.stack([np.asarray(o) for o in out[:3]], axis=1), np.asarray(out[3])


def test_1000_m_per_s_never_passes_a_wall():
    env2 = builtin("env2")
    rng = np.random.default_rng(0)
    poses = random_valid_poses(env2, 1000, rng)
    # Straight at 1000 m/s (a 50 m chord) in every direction: always blocked.
    new, blocked = step(env2, poses, np.full((len(poses), 2), 1000.0))
    assert blocked.all()
    np.testing.assert_allclose(new, poses, atol=1e-5)
    # Fast but not absurd moves (up to 40 m/s, 2 m chords, with turns): where
    # a move is taken the disc stays clear and the centre in a free cell.
    for speed in (5.0, 12.0, 40.0):
        wheels = speed * rng.uniform(0.5, 1.0, size=(len(poses), 2)) * rng.choice([-1, 1], size=(len(poses), 1))
        new, blocked = step(env2, poses, wheels)
        assert (~blocked).any()
        for x, y, _ in new:
            assert reference.disc_clear(env2, x, y, 0.3 - 1e-4)
            assert env2.free[env2.cell_of(x, y)]


def test_swept_disc_matches_reference_in_random_rooms():
    # The JAX test drops the endpoints at convex corners (DESIGN: they never
    # decide); the reference tests every endpoint.  They must agree.
    rng = np.random.default_rng(5)
    params = reference.ReferenceParams()
    checked = 0
    for room in random_rooms(10, seed=21) + [builtin("env2")]:
        grid = (21, 21) if room.shape == (21, 19) else RANDOM_GRID
        arrays = room.arrays(RANDOM_MAX_SEGMENTS, grid_shape=grid)
        poses = random_valid_poses(room, 300, rng)
        speed = rng.choice([0.5, 3.0, 10.0, 60.0], size=(len(poses), 1))
        wheels = speed * rng.uniform(-1.0, 1.0, size=(len(poses), 2))
        # Half the moves aim straight at a point near a wall endpoint (convex
        # or protruding corner), where the dropped tests would matter.
        ends = np.concatenate([room.segments[:, :2], room.segments[:, 2:]])
        for i in range(0, len(poses), 2):
            target = ends[rng.integers(len(ends))] + rng.normal(0.0, 0.4, size=2)
            d = target - poses[i, :2]
            poses[i, 2] = math.atan2(d[1], d[0])
            wheels[i] = np.hypot(*d) / DT
        new, blocked = step(room, poses, wheels, arrays=arrays)
        for p, w, n, b in zip(poses, wheels, new, blocked):
            ref_pose, ref_blocked = reference.step(room, tuple(p), float(w[0]), float(w[1]), params)
            # Skip moves that graze a wall within float32 precision.
            nx, ny, _ = reference.predict(tuple(p), float(w[0]), float(w[1]), params)
            margin = min(reference.segment_segment_distance(p[:2], (nx, ny), s[:2], s[2:]) for s in room.segments)
            if abs(margin - 0.3) < 1e-4:
                continue
            assert b == ref_blocked, (room.name, p, w)
            if not b:
                np.testing.assert_allclose(n, ref_pose, atol=2e-5)
            checked += 1
    assert checked > 3000


def test_spinning_next_to_a_wall_is_never_blocked():
    env2 = builtin("env2")
    gap = 1e-4
    spots = [
        (5.0, 1.0 + 0.3 + gap),  # against the south wall
        (1.3 + gap, 1.3 + gap),  # in the south-west corner
        (6.5, 3.3 + gap),  # on top of the south protrusion
        (7.0 + 0.3 * math.sqrt(0.5) + gap, 3.0 + 0.3 * math.sqrt(0.5) + gap),  # at its tip's corner
        (5.7 - gap, 2.0),  # against its west face
    ]
    for x, y in spots:
        poses = np.array([[x, y, t] for t in np.linspace(-math.pi, math.pi, 16)])
        for w in ([-2.0, 2.0], [2.0, -2.0], [-100.0, 100.0]):
            p = poses
            for _ in range(20):
                p, blocked = step(env2, p, np.tile(w, (len(p), 1)))
                assert not blocked.any(), (x, y, w)
            np.testing.assert_allclose(p[:, :2], poses[:, :2], atol=1e-6)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_wheel_speeds_block_the_step(bad):
    env1 = builtin("env1")
    poses = np.array([[5.0, 5.0, 0.3], [2.5, 1.5, 0.0]])
    for wheels in ([bad, 1.0], [1.0, bad], [bad, bad]):
        new, blocked = step(env1, poses, np.tile(wheels, (2, 1)))
        assert blocked.all() and np.isfinite(new).all()
        np.testing.assert_allclose(new, poses, atol=1e-6)
    # Huge finite speeds too: no NaN, no escape.
    new, blocked = step(env1, poses, np.tile([3e38, -3e38], (2, 1)))
    assert np.isfinite(new).all()


def test_max_wheel_speed_clips():
    env1 = builtin("env1")
    poses = np.array([[5.0, 5.0, 0.0]])
    new, _ = step(env1, poses, [[10.0, 10.0]], params=sim_params(max_wheel_speed=1.0))
    assert new[0, 0] == pytest.approx(5.0 + 1.0 * DT, abs=1e-6)


def test_sim_params_validation():
    p = sim_params()
    assert float(p.dt) == pytest.approx(0.05) and float(p.radius) == pytest.approx(0.3)
    assert float(p.wheel_distance) == pytest.approx(0.3) and float(p.sensor_range) == 1.5
    assert float(p.collision_penalty) == 5 and float(p.wander_penalty) == 1000
    assert float(p.stationary_penalty) == 1000 and math.isinf(float(p.max_wheel_speed))
    assert float(sim_params(wander_penalty=50).stationary_penalty) == 50
    assert float(sim_params(wander_penalty=50, stationary_penalty=7).stationary_penalty) == 7
    for kwargs, field in [
        (dict(dt=0.0), "dt"),
        (dict(radius=-1), "radius"),
        (dict(radius=0.5), "radius"),
        (dict(wheel_distance=math.nan), "wheel_distance"),
        (dict(sensor_range=math.inf), "sensor_range"),
        (dict(collision_penalty=-5), "collision_penalty"),
        (dict(sensor_period=0.5), "sensor_hz"),
        (dict(max_wheel_speed=0.0), "max_wheel_speed"),
        (dict(dt="fast"), "dt"),
    ]:
        with pytest.raises(SimParamsError, match=field):
            sim_params(**kwargs)
    with pytest.raises(SimParamsError, match="speed_limit"):
        sim_params(speed_limit=1.0)
