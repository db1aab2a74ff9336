"""The sensor refresh schedule: simbad 1.4's accumulator rule frame by frame,
the even rule, the rollout and the reference reading the same mask, the
replaced ``sensor_period``, and the reference's defaults."""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import SimParamsError, reference, rollout, sensor_schedule, sim_params
from sims.wallfollow.follower import DEFAULT_GAINS, wall_follower_numpy
from sims.wallfollow.robot import DEFAULTS

from ._helpers import builtin, follower

LAYOUT = dict(max_segments=16, grid_shape=(21, 21))


def simbad_frames(n_frames, dt, hz, acc_type=float):
    """A plain-Python emulation of simbad's sensor update: per frame
    ``acc += dt; if first or acc > 1/hz: refresh; acc -= 1/hz``."""
    period = acc_type(1.0 / hz)
    dt = acc_type(dt)
    acc, first, out = acc_type(0.0), True, []
    for frame in range(n_frames):
        acc = acc_type(acc + dt)
        if first or acc > period:
            out.append(frame)
            acc = acc_type(acc - period)
        first = False
    return out


def test_simbad_rule_at_20_frames_per_second_and_3_hz():
    mask = sensor_schedule(1000, 0.05, 3, "simbad")
    assert mask.dtype == bool and mask.shape == (1000,)
    frames = list(np.nonzero(mask)[0])
    assert frames[:10] == [0, 13, 20, 26, 33, 40, 46, 53, 60, 66]
    assert frames == simbad_frames(1000, 0.05, 3)
    assert mask.sum() == 149
    # The same rule with a float32 accumulator refreshes once more: why the
    # schedule is computed on the host in float64.
    assert len(simbad_frames(1000, 0.05, 3, np.float32)) == 150


@pytest.mark.parametrize(
    "dt, hz", [(0.05, 3), (0.05, 7), (0.05, 2.5), (0.05, 0.5), (0.1, 3), (0.02, 11), (0.05, 20), (0.05, 45)]
)
def test_simbad_rule_frame_by_frame(dt, hz):
    mask = sensor_schedule(700, dt, hz, "simbad")
    assert list(np.nonzero(mask)[0]) == simbad_frames(700, dt, hz)


def test_even_rule():
    mask = sensor_schedule(1000, 0.05, 3, "even")
    assert list(np.nonzero(mask)[0][:8]) == [0, 7, 14, 20, 27, 34, 40, 47]
    assert mask.sum() == 150
    # floor(k * hz * dt) advances, exactly (0.05 * 3 = 3/20).
    want = [k == 0 or (3 * k) // 20 > (3 * (k - 1)) // 20 for k in range(1000)]
    np.testing.assert_array_equal(mask, want)
    assert sensor_schedule(50, 0.05, 20, "even").all()  # once per step
    assert sensor_schedule(50, 0.05, 50, "even").all()  # faster than the steps
    np.testing.assert_array_equal(np.nonzero(sensor_schedule(50, 0.05, 4, "even"))[0], np.arange(0, 50, 5))


@pytest.mark.parametrize("mode", ["simbad", "even"])
@pytest.mark.parametrize("hz", ["every_step", None])
def test_every_step(mode, hz):
    mask = sensor_schedule(30, 0.05, hz, mode)
    assert mask.shape == (30,) and mask.all()
    assert sensor_schedule(0, 0.05, 3, mode).shape == (0,)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_steps=-1),
        dict(n_steps=2.5),
        dict(dt=0.0),
        dict(dt=math.nan),
        dict(hz=0.0),
        dict(hz=-3),
        dict(hz=math.inf),
        dict(hz="fast"),
        dict(mode="uniform"),
    ],
)
def test_invalid_schedules_raise(kwargs):
    args = dict(n_steps=10, dt=0.05, hz=3, mode="simbad") | kwargs
    with pytest.raises(ValueError):
        sensor_schedule(**args)


@functools.lru_cache(maxsize=None)
def masked_run():
    return jax.jit(lambda g, room, p, mask: rollout(follower, g, room, p, 1000, True, sensor_mask=mask))


@functools.lru_cache(maxsize=None)
def plain_run():
    return jax.jit(lambda g, room, p: rollout(follower, g, room, p, 1000, True))


GAINS = jnp.asarray(DEFAULT_GAINS, jnp.float32)


# At 2 m/s, readings held for 1/3 s make the follower weave, and float32 and
# float64 runs part after a few hundred steps in most rooms (a chaotic
# controller, not a disagreement of the models); at 0.5 m/s they agree for
# the whole run.  env2 at 2 m/s, even 3 Hz, is the former sensor_period=20/3
# case.
@pytest.mark.parametrize(
    "name, mode, speed",
    [(room, mode, 0.5) for mode in ("simbad", "even") for room in ("env1", "env2")] + [("env2", "even", 2.0)],
)
def test_masked_rollout_matches_reference(name, mode, speed):
    room = builtin(name)
    mask = sensor_schedule(1000, 0.05, 3, mode)
    gains = list(DEFAULT_GAINS)
    gains[0] = speed
    got = masked_run()(jnp.asarray(gains, jnp.float32), room.arrays(**LAYOUT), sim_params(), mask)
    ref = reference.run(room, wall_follower_numpy(gains), 1000, sensor_mask=mask)
    np.testing.assert_array_equal(np.asarray(got.fitness_trace), ref.fitness_trace)
    np.testing.assert_array_equal(np.asarray(got.collisions_trace), ref.collisions_trace)
    np.testing.assert_allclose(np.asarray(got.trajectory), ref.trajectory, atol=1e-3)
    # A slower refresh changes the run (the schedule is really read).
    every = reference.run(room, wall_follower_numpy(gains), 1000)
    assert np.abs(every.trajectory - ref.trajectory).max() > 1e-2


def test_every_step_mask_is_bit_identical_to_no_mask():
    room = builtin("env2").arrays(**LAYOUT)
    want = plain_run()(GAINS, room, sim_params())
    for mask in (np.ones(1000, bool), np.ones(1001, bool), sensor_schedule(1000, 0.05, "every_step")):
        got = masked_run()(GAINS, room, sim_params(), mask)
        for a, b in zip(want, got):
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes()


def test_one_compile_serves_every_schedule():
    fn = masked_run()
    room = builtin("env1").arrays(**LAYOUT)
    fn(GAINS, room, sim_params(), sensor_schedule(1000, 0.05, 3, "simbad"))
    before = fn._cache_size()
    for hz in (1, 5, 7.5):
        fn(GAINS, room, sim_params(), sensor_schedule(1000, 0.05, hz, "even"))
    assert fn._cache_size() == before


def test_mask_shape_is_checked():
    room = builtin("env1").arrays(**LAYOUT)
    with pytest.raises(ValueError, match="sensor_mask"):
        rollout(follower, GAINS, room, sim_params(), 10, sensor_mask=np.ones(12, bool))


def test_sensor_period_is_replaced():
    for period in (20 / 3, 2, 0.5, 1.0):
        with pytest.raises(SimParamsError, match="sensor_hz") as err:
            sim_params(sensor_period=period)
        assert "sensor_schedule" in str(err.value) and "sensor_period" in str(err.value)
    with pytest.raises(TypeError):
        reference.ReferenceParams(sensor_period=20 / 3)


def test_reference_defaults_equal_the_simulator_defaults():
    ref = {f.name: f.default for f in dataclasses.fields(reference.ReferenceParams)}
    assert set(ref) == set(DEFAULTS)
    for name, value in DEFAULTS.items():
        assert ref[name] == value, name
    # And the traced defaults are those numbers in float32.
    for name, value in sim_params()._asdict().items():
        assert float(value) == float(np.float32(DEFAULTS[name])), name
