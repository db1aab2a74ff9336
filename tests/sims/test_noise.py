"""Sensor and motor noise: reproducible from the key, per-step streams by
fold_in, bit-identical runs at zero noise, readings kept in range, and the
same noisy run as the float64 reference fed the same normals."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import noise_normals, reference, rollout, rollout_batch, sensor_schedule, sim_params
from sims.wallfollow.follower import DEFAULT_GAINS, wall_follower_numpy

from ._helpers import builtin, follower

LAYOUT = dict(max_segments=16, grid_shape=(21, 21))
N_STEPS = 200
GAINS = jnp.asarray(DEFAULT_GAINS, jnp.float32)
ROOM = builtin("env2")
ARR = ROOM.arrays(**LAYOUT)


@functools.lru_cache(maxsize=None)
def run_fn(n_steps, with_key, with_mask=False):
    """jit(rollout) of the follower, optionally with a key and a mask."""

    def one(g, room, p, key, mask):
        return rollout(
            follower, g, room, p, n_steps, True, key=key if with_key else None, sensor_mask=mask if with_mask else None
        )

    return jax.jit(one)


def run(params, key=None, n_steps=N_STEPS, mask=None):
    fn = run_fn(n_steps, key is not None, mask is not None)
    return fn(GAINS, ARR, params, key, mask)


def same(a, b):
    return all(np.asarray(u).tobytes() == np.asarray(v).tobytes() for u, v in zip(a, b))


NOISY = sim_params(sensor_noise=0.05, motor_noise=0.1)


def test_same_key_same_run_and_different_keys_differ():
    a = run(NOISY, jax.random.key(0))
    b = run(NOISY, jax.random.key(0))
    c = run(NOISY, jax.random.key(1))
    assert same(a, b)
    assert not np.array_equal(np.asarray(a.trajectory), np.asarray(c.trajectory))


@pytest.mark.parametrize("levels", [dict(), dict(sensor_noise=0.0, motor_noise=0.0)])
def test_zero_noise_with_a_key_is_bit_identical_to_no_key(levels):
    want = run(sim_params(**levels))
    got = run(sim_params(**levels), jax.random.key(3))
    assert same(want, got)


def test_each_noise_source_alone_changes_the_run():
    plain = run(sim_params())
    for levels in (dict(sensor_noise=0.05), dict(motor_noise=0.1)):
        got = run(sim_params(**levels), jax.random.key(0))
        assert not np.array_equal(np.asarray(got.trajectory), np.asarray(plain.trajectory)), levels


def test_step_streams_do_not_depend_on_the_run_length():
    # Step k's draws come from fold_in(key, k): a shorter run is a prefix.
    key = jax.random.key(5)
    short = run(NOISY, key, n_steps=100)
    long = run(NOISY, key)
    np.testing.assert_array_equal(np.asarray(short.trajectory), np.asarray(long.trajectory)[:101])
    np.testing.assert_array_equal(np.asarray(short.fitness_trace), np.asarray(long.fitness_trace)[:101])
    s, m = noise_normals(key, 100)
    s2, m2 = noise_normals(key, 150)
    np.testing.assert_array_equal(np.asarray(s), np.asarray(s2)[:100])
    np.testing.assert_array_equal(np.asarray(m), np.asarray(m2)[:100])


def in_range_spin(_, readings):
    """Spin on the spot (never blocked) while every reading lies in [0, 1.5];
    any reading outside makes the speeds NaN, a blocked step."""
    ok = jnp.all((readings >= 0.0) & (readings <= 1.5))
    return jnp.where(ok, jnp.asarray([-1.0, 1.0]), jnp.nan)


def test_noisy_readings_stay_in_range():
    # 1 m of noise near walls pushes many readings below 0 and above the
    # range before the clip; spinning in place never collides otherwise.
    fn = jax.jit(lambda p, key: rollout(in_range_spin, None, ARR, p, 500, key=key))
    got = fn(sim_params(sensor_noise=1.0), jax.random.key(0))
    assert int(got.collisions) == 0
    # The check itself works: a reading forced out of range is caught.
    bad = jax.jit(lambda: rollout(lambda _, r: in_range_spin(_, r + 2.0), None, ARR, sim_params(), 5))()
    assert int(bad.collisions) == 5


def test_noise_levels_are_a_vmapped_sweep_axis():
    levels = [0.0, 0.02, 0.1]
    params = jax.tree.map(lambda *xs: jnp.stack(xs), *[sim_params(motor_noise=m, sensor_noise=m) for m in levels])
    gains = jnp.asarray([DEFAULT_GAINS] * len(levels), jnp.float32)
    key = jax.random.key(2)
    got = rollout_batch(follower, gains, ARR, params, n_steps=N_STEPS, trajectory=True, params_axis=0, key=key)
    plain = rollout_batch(follower, gains[:1], ARR, sim_params(), n_steps=N_STEPS, trajectory=True)
    np.testing.assert_allclose(np.asarray(got.trajectory[0]), np.asarray(plain.trajectory[0]), atol=1e-5)
    assert not np.allclose(np.asarray(got.trajectory[1]), np.asarray(got.trajectory[0]))
    # Robot i runs with fold_in(key, i): same controller, different noise.
    same_params = rollout_batch(follower, gains[:2], ARR, NOISY, n_steps=50, trajectory=True, key=key)
    assert not np.array_equal(np.asarray(same_params.trajectory[0]), np.asarray(same_params.trajectory[1]))


@pytest.mark.parametrize("schedule", [None, "simbad"])
def test_noisy_run_matches_reference_with_the_same_normals(schedule):
    key = jax.random.key(9)
    mask = None if schedule is None else sensor_schedule(N_STEPS, 0.05, 3.0, schedule)
    got = run(NOISY, key, mask=mask)
    s, m = (np.asarray(a, np.float64) for a in noise_normals(key, N_STEPS))
    ref = reference.run(
        ROOM,
        wall_follower_numpy(),
        N_STEPS,
        reference.ReferenceParams(sensor_noise=0.05, motor_noise=0.1),
        sensor_mask=mask,
        sensor_normals=s,
        motor_normals=m,
    )
    np.testing.assert_allclose(np.asarray(got.trajectory), ref.trajectory, atol=1e-3)
    np.testing.assert_array_equal(np.asarray(got.collisions_trace), ref.collisions_trace)
    np.testing.assert_array_equal(np.asarray(got.fitness_trace), ref.fitness_trace)
    # The noise did something: the noiseless reference run differs.
    clean = reference.run(ROOM, wall_follower_numpy(), N_STEPS, sensor_mask=mask)
    assert np.abs(clean.trajectory - ref.trajectory).max() > 1e-2


def test_noise_parameters_are_validated():
    from sims.wallfollow import SimParamsError

    for name in ("sensor_noise", "motor_noise"):
        for bad in (-0.1, float("nan"), float("inf")):
            with pytest.raises(SimParamsError, match=name):
                sim_params(**{name: bad})
