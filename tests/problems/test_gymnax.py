"""The ``gymnax`` problem: inputs and outputs from the environment's spaces,
fitness the mean return of its episodes (checked against gymnax's own
loop), one-line errors for what it cannot read, and no gymnax import until
a config asks for it."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("gymnax")

import gymnax  # noqa: E402

from gepjax.experiments import build  # noqa: E402
from gepjax.experiments.config import Config, ConfigError  # noqa: E402
from gepjax.genome import random_population  # noqa: E402
from gepjax.problems.gymnax import env_info, policy_fn  # noqa: E402
from gepjax.program import decode  # noqa: E402


def _cfg(**kw):
    base = dict(
        task="gymnax", function_set="neural", head=3, genes=1, combine="single", weight_array_size=10, population=6
    )
    return Config(**{**base, **kw})


def test_listing_problems_imports_no_gymnax():
    code = (
        "import json, sys, gepjax; gepjax.problem_names(); import gepjax.experiments.config; "
        "print(json.dumps(sorted(sys.modules)))"
    )
    mods = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    assert not [m for m in mods if m.split(".")[0] in ("gymnax", "flax", "evosax")]


def test_inputs_and_outputs_come_from_the_environment():
    cp = _cfg(env="CartPole-v1")
    assert cp.terminals == ("x", "x_dot", "theta", "theta_dot") and cp.spec().n_outputs == 1
    ac = _cfg(env="Acrobot-v1", genes=3, combine="multi")
    assert ac.terminals == ("cos1", "sin1", "cos2", "sin2", "dtheta1", "dtheta2")
    assert ac.problem.outputs(ac) == 3  # auto: argmax over three actions
    two = _cfg(env="CartPole-v1", genes=2, combine="multi", discrete_output="argmax")
    assert two.problem.outputs(two) == 2
    pend = _cfg(env="Pendulum-v1", success_return=-200.0)
    assert len(pend.terminals) == 3 and pend.problem.outputs(pend) == 1
    unnamed = _cfg(env="MemoryChain-bsuite", success_return=1.0)  # an environment that names no entry
    assert unnamed.terminals == ("o0", "o1", "o2")
    assert build.instances(_cfg(env="CartPole-v1", rooms=["cp"]))[0].max_fitness == 500.0
    assert build.instances(ac)[0].max_fitness == -100.0


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(env="NoSuchEnv-v0"), "env"),
        (dict(env="Breakout-MinAtar"), "env"),  # an image observation
        (dict(env="FrozenLake-misc"), "env"),  # a Discrete observation
        (dict(env="Acrobot-v1", discrete_output="sign"), "discrete_output"),
        (dict(env="Acrobot-v1"), "genes"),  # three actions, one output
        (dict(env="Pendulum-v1"), "success_return"),  # no documented solved return
        (dict(env="CartPole-v1", terminals=["x", "omega"]), "terminals"),
        (dict(env="CartPole-v1", episodes=0), "episodes"),
    ],
)
def test_what_it_cannot_read_is_a_one_line_error(kw, key):
    with pytest.raises(ConfigError) as e:
        _cfg(**kw)
    assert e.value.key == key and "\n" not in str(e.value)


def test_box_actions_are_clipped():
    """Pendulum's torque in [-2, 2]: a program that outputs theta_dot."""
    info = env_info("Pendulum-v1")
    cfg = _cfg(env="Pendulum-v1", success_return=-200.0, function_set="arithmetic", head=1)
    spec = cfg.spec()
    pop = random_population(jax.random.key(0), spec, 1)
    pop = pop._replace(genes=pop.genes.at[0, 0, 0].set(spec.n_functions + 2))  # the root is 'theta_dot'
    prog = decode(spec, jax.tree.map(lambda a: a[0], pop), build.eval_params_of(cfg))
    policy = policy_fn(spec, info, "box", (0, 1, 2))
    assert policy(prog, jnp.array([0.0, 0.0, 7.0])).shape == (1,)
    assert float(policy(prog, jnp.array([0.0, 0.0, 7.0]))[0]) == 2.0
    assert float(policy(prog, jnp.array([0.0, 0.0, -0.5]))[0]) == -0.5


def test_fitness_is_the_mean_return_of_gymnax_episodes():
    """The task against a plain loop over gymnax's own ``step_env`` with the
    keys the problem documents: episode ``e`` from ``fold_in(key, e)``."""
    cfg = _cfg(env="CartPole-v1", episodes=3, population=5)
    task, inst = build.build_task(cfg), build.instances(cfg)[0]
    spec, ep = cfg.spec(), build.eval_params_of(cfg)
    pop = random_population(jax.random.key(1), spec, 5)
    programs = jax.vmap(decode, in_axes=(None, 0, None))(spec, pop, ep)
    key = jax.random.key(7)
    got = np.asarray(jax.jit(task.fitness)(programs, key, inst.params))

    env, params = gymnax.make("CartPole-v1")
    policy = jax.jit(policy_fn(spec, env_info("CartPole-v1"), "sign", (0, 1, 2, 3)))
    step = jax.jit(env.step_env)
    want = []
    for i in range(5):
        prog = jax.tree.map(lambda a: a[i], programs)  # noqa: B023
        rets = []
        for e in range(3):
            k = jax.random.fold_in(key, e)
            obs, state = env.reset_env(jax.random.fold_in(k, 0), params)
            ret, t = 0.0, 0
            while True:
                obs, state, r, term, _ = step(
                    jax.random.fold_in(jax.random.fold_in(k, 1), t), state, policy(prog, obs), params
                )
                ret, t = ret + float(r), t + 1
                if bool(term) or t >= 500:
                    break
            rets.append(ret)
        want.append(np.mean(rets))
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert len(set(got.tolist())) > 1
