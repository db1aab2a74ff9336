"""The robot as a gymnax environment: an episode's return is ``rollout``'s
fitness (the follower, random GEP-NN controllers, noise, sensor schedules),
1,000 environments in one jitted scan, gymnax's wrappers, one trace."""

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("gymnax")

from gymnax.wrappers import FlattenObservationWrapper, LogWrapper  # noqa: E402

from gepjax import program as prog_lib  # noqa: E402
from gepjax.activations import eval_params  # noqa: E402
from gepjax.genome import GenomeSpec, function_set, random_population  # noqa: E402
from sims.wallfollow import SENSOR_NAMES, WallFollowEnv, make_env, rollout  # noqa: E402
from sims.wallfollow.follower import default_gains, wall_follower  # noqa: E402

SPEC = GenomeSpec(
    head=4,
    n_genes=2,
    functions=function_set("neural"),
    terminals=SENSOR_NAMES,
    neural=True,
    has_dt=True,
    weight_array_size=100,
    combine="multi",
)


def follower(gains, readings):
    return wall_follower(gains, readings)


def gepnn(program, readings):
    return prog_lib.apply(SPEC, program, readings)


@functools.partial(jax.jit, static_argnames=("env", "controller", "steps"))
def env_returns(env, controller, ctrl_states, params, keys, steps):
    """Each controller's return over one episode through ``env.step``
    (auto-reset included), reset with its key; and each step's truncation."""

    def one(ctrl, key):
        obs, state = env.reset(key, params)

        def body(carry, k):
            obs, state, ret = carry
            obs, state, reward, _, truncated, _ = env.step(k, state, controller(ctrl, obs), params)
            return (obs, state, ret + reward), truncated

        step_keys = jax.random.split(jax.random.fold_in(key, 1), steps)
        (_, _, ret), truncated = jax.lax.scan(body, (obs, state, jnp.float32(0.0)), step_keys)
        return ret, truncated

    return jax.vmap(one)(ctrl_states, keys)


@functools.partial(jax.jit, static_argnames=("controller", "steps", "noisy"))
def rollout_fitness(controller, ctrl_states, params, keys, steps, noisy):
    def one(ctrl, key):
        return rollout(
            controller,
            ctrl,
            params.room,
            params.sim,
            steps,
            sensor_mask=params.sensor_mask,
            key=key if noisy else None,
            collision=params.collision,
        ).fitness

    return jax.vmap(one)(ctrl_states, keys)


def returns_and_fitness(env, params, controller, ctrl_states, seed=0):
    n = jax.tree.leaves(ctrl_states)[0].shape[0]
    steps = int(params.max_steps_in_episode)
    keys = jax.random.split(jax.random.key(seed), n)
    ret, truncated = env_returns(env, controller, ctrl_states, params, keys, steps)
    truncated = np.asarray(truncated)
    assert truncated[:, -1].all() and not truncated[:, :-1].any(), "done after the configured steps, not before"
    fit = rollout_fitness(controller, ctrl_states, params, keys, steps, params.noisy)
    return np.asarray(ret), np.asarray(fit)


@pytest.fixture(scope="module")
def programs():
    pop = random_population(jax.random.key(3), SPEC, 20)
    return jax.vmap(prog_lib.decode, in_axes=(None, 0, None))(SPEC, pop, eval_params("ramp"))


def test_make_env_is_a_gymnax_environment():
    env, params = make_env("env1", steps=50, max_wheel_speed=1.5, sensor_hz=3)
    assert isinstance(env, WallFollowEnv) and env.name == "WallFollow-env1" and env.num_actions == 2
    assert params.max_steps_in_episode == 50 and params.sensor_mask.shape == (51,)
    assert env.observation_space(params).shape == (8,) and float(env.observation_space(params).high) == 1.5
    act = env.action_space(params)
    assert act.shape == (2,) and float(act.high) == 1.5 and float(act.low) == -1.5
    assert not params.noisy and make_env("env1", motor_noise=0.1)[1].noisy


@pytest.mark.parametrize(
    "bad",
    [
        dict(collision="bogus"),
        dict(steps=0),
        dict(max_wheel_speed=-1.0),
        dict(room="no-such-room"),
        dict(sensor_hz=-3),
        dict(sensor_mask=np.ones(7, bool)),
    ],
)
def test_bad_settings_raise(bad):
    with pytest.raises((ValueError, OSError)):
        make_env(**{"room": "env1", "steps": 10, **bad})


def test_follower_return_is_the_rollout_fitness():
    """1000 steps in env2: the follower reaches Table I's maximum, every step
    and at simbad's 3 Hz (one compile: the schedule is traced)."""
    gains = default_gains()[None]
    env, _ = make_env("env2", steps=1000)
    for hz in ("every_step", 3):
        _, params = make_env("env2", steps=1000, sensor_hz=hz)
        ret, fit = returns_and_fitness(env, params, follower, gains)
        np.testing.assert_array_equal(ret, fit)
        if hz == "every_step":
            assert ret[0] == 76.0


def test_random_gepnn_returns_are_the_rollout_fitness(programs):
    env, params = make_env("env2", steps=300)
    ret, fit = returns_and_fitness(env, params, gepnn, programs)
    np.testing.assert_array_equal(ret, fit)
    # Another schedule and a penalty that is no integer: same compile, sums of float32 increments.
    _, p3 = make_env("env2", steps=300, sensor_hz=3, sensor_schedule="even", collision_penalty=0.3)
    ret, fit = returns_and_fitness(env, p3, gepnn, programs, seed=1)
    np.testing.assert_allclose(ret, fit, rtol=1e-5)
    assert len(set(fit.tolist())) > 3  # the controllers differ


def test_noisy_returns_are_the_rollout_fitness_with_the_same_keys(programs):
    """Noise keyed by the reset key, in a generated room, with the
    predicted-disc collision rule and a wheel-speed clip."""
    env, params = make_env(
        "generated:3", steps=200, sensor_noise=0.05, motor_noise=0.1, collision="predicted", max_wheel_speed=1.0
    )
    ret, fit = returns_and_fitness(env, params, gepnn, programs, seed=2)
    np.testing.assert_array_equal(ret, fit)
    ret2, _ = returns_and_fitness(env, params, gepnn, programs, seed=3)
    assert (ret2 != ret).any(), "other keys, other noise"


def test_thousand_environments_in_one_jitted_scan():
    env, params = make_env("generated:1", steps=12)
    n = 1000

    @jax.jit
    def run(key):
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)

        def body(carry, k):
            obs, state, ret = carry
            ka, ks = jax.random.split(k)
            action = jax.random.uniform(ka, (n, 2), minval=-2.0, maxval=2.0)
            obs, state, r, term, trunc, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(ks, n), state, action, params
            )
            return (obs, state, ret + r), (trunc, term, info["fitness"])

        (obs, state, ret), (trunc, term, f) = jax.lax.scan(body, (obs, state, jnp.zeros(n)), jax.random.split(key, 12))
        return obs, state, ret, trunc, term, f

    obs, state, ret, trunc, term, f = run(jax.random.key(0))
    assert obs.shape == (n, 8) and ret.shape == (n,)
    assert np.asarray(trunc[-1]).all() and not np.asarray(trunc[:-1]).any() and not np.asarray(term).any()
    np.testing.assert_array_equal(ret, f[-1])  # the return is equation (8) at the end
    assert (np.asarray(state.time) == 0).all()  # auto-reset after the last step
    assert np.isfinite(np.asarray(obs)).all() and len(np.unique(np.asarray(ret))) > 1


def test_gymnax_wrappers_accept_it():
    env, params = make_env("env2", steps=1000)
    wrapped = LogWrapper(FlattenObservationWrapper(env))
    gains = default_gains()

    @jax.jit
    def run(key):
        obs, state = wrapped.reset(key, params)

        def body(carry, k):
            obs, state = carry
            obs, state, r, term, trunc, info = wrapped.step(k, state, follower(gains, obs), params)
            return (obs, state), (info["returned_episode_returns"], info["returned_episode"])

        return jax.lax.scan(body, (obs, state), jax.random.split(key, 1000))[1]

    returns, done = run(jax.random.key(0))
    assert bool(done[-1]) and not np.asarray(done[:-1]).any()
    assert float(returns[-1]) == 76.0  # the follower's fitness in env2 (Table I)
    assert wrapped.observation_space(params).shape == (8,)


def test_step_traces_once():
    env, params = make_env("env1", steps=20, max_wheel_speed=0.5)
    chex.clear_trace_counter()
    step = jax.jit(chex.assert_max_traces(env.step, n=1))
    obs, state = env.reset(jax.random.key(0), params)
    _, s1, *_ = step(jax.random.key(1), state, jnp.array([10.0, 10.0]), params)
    _, s2, *_ = step(jax.random.key(2), s1, jnp.array([0.5, 0.5]), params.replace(collision_penalty=jnp.float32(2.0)))
    # the action is clipped to max_wheel_speed: 10 m/s moves as 0.5 m/s does
    _, s3, *_ = step(jax.random.key(3), state, jnp.array([0.5, 0.5]), params)
    assert float(s1.x) == float(s3.x) and float(s1.y) == float(s3.y)
    assert float(s2.x) != float(s1.x) or float(s2.y) != float(s1.y)
