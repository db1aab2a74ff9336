"""Rollouts against the NumPy reference, fitness (equation 8), and compile-once."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import reference, rollout, rollout_batch, room_from_map, sim_params, stack_rooms
from sims.wallfollow.follower import DEFAULT_GAINS, wall_follower_numpy

from ._helpers import batched_rollout, builtin, constant, follower, tanh_linear, tanh_linear_numpy

# One array layout for every room here, so each controller compiles once.
LAYOUT = dict(max_segments=16, grid_shape=(21, 21))
ROOMS = ("env1", "env2")


def arrays(room):
    return room.arrays(**LAYOUT)


def ref_params(**kw):
    return reference.ReferenceParams(**kw)


@pytest.fixture(scope="module")
def follower_runs():
    """The wall follower in both rooms, 1000 steps, JAX and reference."""
    run = batched_rollout(follower, 1000)
    out = {}
    for name in ROOMS:
        room = builtin(name)
        jax_out = run(jnp.asarray([DEFAULT_GAINS], jnp.float32), arrays(room), sim_params())
        out[name] = (
            jax.tree.map(lambda a: np.asarray(a[0]), jax_out),
            reference.run(room, wall_follower_numpy(), 1000),
        )
    return out


@pytest.mark.parametrize("name, best", [("env1", 72), ("env2", 76)])
def test_follower_reaches_the_maximum_and_matches_reference_exactly(follower_runs, name, best):
    got, ref = follower_runs[name]
    assert got.fitness == best == ref.fitness
    assert got.covered == best and got.collisions == 0 and got.wandering == 0 and not got.stationary
    np.testing.assert_array_equal(got.fitness_trace, ref.fitness_trace)
    np.testing.assert_array_equal(got.collisions_trace, ref.collisions_trace)
    assert got.trajectory.shape == (1001, 3)
    np.testing.assert_allclose(got.trajectory, ref.trajectory, atol=1e-3)
    np.testing.assert_allclose(got.final_pose, ref.trajectory[-1], atol=1e-3)
    # Within 50 virtual seconds (1000 steps), the paper's evaluation time.
    assert np.argmax(got.fitness_trace >= best) < 1000


@pytest.mark.parametrize("name", ROOMS)
def test_random_controllers_match_reference_step_for_step(name):
    room = builtin(name)
    rng = np.random.default_rng(42 + len(name))
    w = rng.normal(0.0, 1.0, size=(8, 2, 9)).astype(np.float32)
    w[:, :, 8] += 0.5  # mostly forward, so the robots go places and collide
    run = batched_rollout(tanh_linear, 50)
    got = run(jnp.asarray(w), arrays(room), sim_params())
    collided = 0
    for i in range(len(w)):
        ref = reference.run(room, tanh_linear_numpy(w[i]), 50)
        np.testing.assert_allclose(np.asarray(got.trajectory[i]), ref.trajectory, atol=1e-3)
        np.testing.assert_array_equal(np.asarray(got.collisions_trace[i]), ref.collisions_trace)
        np.testing.assert_array_equal(np.asarray(got.fitness_trace[i]), ref.fitness_trace)
        assert float(got.fitness[i]) == ref.fitness and int(got.collisions[i]) == ref.collisions
        assert int(got.covered[i]) == ref.covered and int(got.wandering[i]) == ref.wandering
        collided += ref.collisions > 0
    assert collided > 0  # the collision path was exercised


@pytest.fixture(scope="module")
def constant_run():
    return batched_rollout(constant, 1000)


def test_standing_still_and_spinning_score_one_minus_wp(constant_run):
    room = builtin("env1")
    v = jnp.asarray([[0.0, 0.0], [-1.0, 1.0], [2.0, -2.0]], jnp.float32)
    got = constant_run(v, arrays(room), sim_params())
    np.testing.assert_array_equal(np.asarray(got.fitness), [1 - 1000] * 3)
    assert np.asarray(got.stationary).all()
    np.testing.assert_array_equal(np.asarray(got.covered), [1, 1, 1])
    np.testing.assert_array_equal(np.asarray(got.collisions), [0, 0, 0])


def test_driving_into_the_middle_pays_the_wandering_penalty(constant_run):
    # env1 with the robot facing north: straight up column 2 crosses the
    # 17 interior cells of that column, then pushes against the north wall.
    room = room_from_map(open_map("env1").replace(">", "^"), name="env1-north")
    # 0.97 m/s: no step ends exactly at touching distance (1 m/s would, and
    # float32 and float64 may then disagree on that one step).
    got = constant_run(jnp.asarray([[0.97, 0.97]], jnp.float32), arrays(room), sim_params())
    ref = reference.run(room, lambda r: (0.97, 0.97), 1000)
    assert int(got.wandering[0]) == ref.wandering == 17
    assert int(got.covered[0]) == ref.covered == 2
    assert int(got.collisions[0]) == ref.collisions > 0
    assert float(got.fitness[0]) == ref.fitness == 2 - 5 * ref.collisions - 1000 * 17
    np.testing.assert_array_equal(np.asarray(got.fitness_trace[0]), ref.fitness_trace)


def open_map(name):
    from importlib import resources

    return resources.files("sims.wallfollow").joinpath("maps", f"{name}.txt").read_text()


def test_penalties_are_parameters(constant_run):
    room = builtin("env1")
    p = sim_params(collision_penalty=2.0, wander_penalty=10.0, stationary_penalty=3.0)
    v = jnp.asarray([[0.0, 0.0], [1.0, 1.0], [0.8, 1.0]], jnp.float32)
    got = constant_run(v, arrays(room), p)
    for i in range(3):
        want = (
            int(got.covered[i]) - 2 * int(got.collisions[i]) - 10 * int(got.wandering[i]) - 3 * bool(got.stationary[i])
        )
        assert float(got.fitness[i]) == want
    assert float(got.fitness[0]) == 1 - 3
    # Driving east along the south wall into the east wall: covered cells,
    # then blocked steps.
    assert int(got.collisions[1]) > 0 and int(got.wandering[1]) == 0


def test_non_finite_controller_output_stays_finite(constant_run):
    room = builtin("env2")
    v = jnp.asarray([[jnp.nan, 1.0], [jnp.inf, jnp.inf], [1e30, -1e30]], jnp.float32)
    got = constant_run(v, arrays(room), sim_params())
    assert np.isfinite(np.asarray(got.trajectory)).all()
    np.testing.assert_array_equal(np.asarray(got.collisions[:2]), [1000, 1000])
    np.testing.assert_array_equal(np.asarray(got.fitness[:2]), [1 - 5 * 1000 - 1000] * 2)


@pytest.mark.parametrize("overrides", [dict(max_wheel_speed=1.5), dict(wheel_distance=0.4)])
def test_options_match_reference(overrides):
    room = builtin("env2")
    run = batched_rollout(follower, 1000)
    got = run(jnp.asarray([DEFAULT_GAINS], jnp.float32), arrays(room), sim_params(**overrides))
    ref = reference.run(room, wall_follower_numpy(), 1000, ref_params(**overrides))
    np.testing.assert_array_equal(np.asarray(got.fitness_trace[0]), ref.fitness_trace)
    np.testing.assert_allclose(np.asarray(got.trajectory[0]), ref.trajectory, atol=1e-3)


def test_stacked_rooms_vmap_over_the_room_axis():
    rooms = stack_rooms([builtin("env1"), builtin("env2")], **LAYOUT)
    gains = jnp.asarray([DEFAULT_GAINS] * 2, jnp.float32)
    got = rollout_batch(follower, gains, rooms, sim_params(), room_axis=0)
    np.testing.assert_array_equal(np.asarray(got.fitness), [72, 76])


@chex.assert_max_traces(n=1)
def counted_linear(w, readings):
    """``tanh_linear``; chex raises if it is traced a second time."""
    return tanh_linear(w, readings)


def test_2000_controllers_compile_once():
    controller = counted_linear
    room = arrays(builtin("env1"))
    params = sim_params()
    before = rollout_batch._cache_size()
    outs = []
    for seed in range(2):
        w = jnp.asarray(np.random.default_rng(seed).normal(size=(2000, 2, 9)), jnp.float32)
        out = rollout_batch(controller, w, room, params, n_steps=50)
        outs.append(out)
        chex.assert_shape(out.fitness, (2000,))
    # Another room of the same layout and other penalties: still no retrace.
    rollout_batch(controller, w, arrays(builtin("env2")), sim_params(wander_penalty=1.0), n_steps=50)
    assert rollout_batch._cache_size() == before + 1
    assert not np.array_equal(np.asarray(outs[0].fitness), np.asarray(outs[1].fitness))


def test_single_robot_rollout_without_vmap(follower_runs):
    # The one-robot path (no batching rule involved) gives the same run.
    room = builtin("env2")
    run = jax.jit(lambda g, ra, p: rollout(follower, g, ra, p, 300, trajectory=True))
    got = run(jnp.asarray(DEFAULT_GAINS, jnp.float32), arrays(room), sim_params())
    want, _ = follower_runs["env2"]
    np.testing.assert_allclose(np.asarray(got.trajectory), want.trajectory[:301], atol=1e-4)
    np.testing.assert_array_equal(np.asarray(got.fitness_trace), want.fitness_trace[:301])
