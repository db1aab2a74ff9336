"""GEP-NN against evosax's Open_ES on gymnax's classic control tasks.

GEP-NN: ``configs/cartpole.toml`` and ``configs/acrobot.toml`` (ramp and
linear, Table III settings) through ``gepjax.sweep``.  Open_ES: an MLP (one
tanh hidden layer of ``HIDDEN`` units, argmax over one output per action),
evosax's defaults except the learning rate and noise scale (sgd 0.05,
noise 0.1: fixed, not tuned, the middle of the robot's grid).  Both
sides: population 100, the same generations, fitness the mean return of
``episodes`` episodes per member, fresh starts every generation, every
member from the same starts, episodes stepped as the ``gymnax`` problem
steps them.  Each run's best is then scored over 164 fresh episodes.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile

import numpy as np
import tomllib

from benchmarks.peers.common import Table, Timer, figure, first_success, success_curve

ENVS = {"CartPole-v1": "cartpole.toml", "Acrobot-v1": "acrobot.toml"}
HIDDEN = 16
LR, SIGMA = 0.05, 0.1
FRESH = 164


@dataclasses.dataclass
class Sizes:
    population: int = 100
    generations: int = 100
    runs: int = 20
    episodes: int = 4
    fresh: int = FRESH
    envs: tuple[str, ...] = tuple(ENVS)


def _config(env_id: str) -> pathlib.Path:
    return pathlib.Path(__file__).resolve().parents[2] / "configs" / ENVS[env_id]


def mean_returns(env, env_params, max_steps: int, act, pop_params, key, episodes: int):
    """``(pop,)`` mean return over ``episodes`` episodes of every member of
    ``pop_params`` (``act(params, obs) -> action``), every member from the
    same starts; keys as the ``gymnax`` problem draws them."""
    import jax
    import jax.numpy as jnp

    ep_keys = jax.vmap(lambda e: jax.random.fold_in(key, e))(jnp.arange(episodes))
    pop = jax.tree.leaves(pop_params)[0].shape[0]
    reset = jax.vmap(
        jax.vmap(lambda k: env.reset_env(jax.random.fold_in(k, 0), env_params)), in_axes=None, axis_size=pop
    )
    obs, state = reset(ep_keys)

    def step(p, k, o, s, t):
        o, s, r, term, _ = env.step_env(jax.random.fold_in(jax.random.fold_in(k, 1), t), s, act(p, o), env_params)
        return o, s, jnp.asarray(r, jnp.float32), term | env.is_truncated(s, env_params)

    steps = jax.vmap(jax.vmap(step, in_axes=(None, 0, 0, 0, None)), in_axes=(0, None, 0, 0, None))

    def body(c):
        t, obs, state, ret, alive = c
        obs, state, r, done = steps(pop_params, ep_keys, obs, state, t)
        return t + 1, obs, state, ret + jnp.where(alive, r, 0.0), alive & ~done

    carry = (jnp.zeros((), jnp.int32), obs, state, jnp.zeros((pop, episodes)), jnp.ones((pop, episodes), bool))
    ret = jax.lax.while_loop(lambda c: (c[0] < max_steps) & jnp.any(c[4]), body, carry)[3]
    return jnp.mean(ret, axis=1)


def _mlp(n_obs: int, n_act: int):
    import jax.numpy as jnp

    tpl = {
        "w1": jnp.zeros((n_obs, HIDDEN)),
        "b1": jnp.zeros(HIDDEN),
        "w2": jnp.zeros((HIDDEN, n_act)),
        "b2": jnp.zeros(n_act),
    }

    def act(p, o):
        return jnp.argmax(jnp.tanh(o @ p["w1"] + p["b1"]) @ p["w2"] + p["b2"]).astype(jnp.int32)

    return tpl, act


def run_open_es(env_id: str, sizes: Sizes, lr: float, sigma: float):
    """Open_ES runs ``0 .. runs-1``: ``(best (runs, G), mean (runs, G),
    fresh (runs, fresh), seconds)``."""
    import evosax.algorithms as ea
    import jax
    import jax.numpy as jnp
    import optax
    from jax.flatten_util import ravel_pytree

    from gepjax.problems.gymnax import env_info

    info = env_info(env_id)
    env, params = info.env, info.params
    tpl, act = _mlp(len(info.obs_names), info.n_actions)
    es = ea.Open_ES(sizes.population, tpl, optimizer=optax.sgd(lr), std_schedule=optax.constant_schedule(sigma))
    unravel = ravel_pytree(tpl)[1]

    def run(key):
        k_init, k_loop, k_fresh = jax.random.split(key, 3)
        state = es.init(k_init, tpl, es.default_params)

        def gen(state, k):
            k_ask, k_fit, k_tell = jax.random.split(k, 3)
            pop, state = es.ask(k_ask, state, es.default_params)
            r = mean_returns(env, params, info.max_steps, act, pop, k_fit, sizes.episodes)
            state, _ = es.tell(k_tell, pop, -r, state, es.default_params)
            return state, (jnp.max(r), jnp.mean(r))

        state, (best, mean) = jax.lax.scan(gen, state, jax.random.split(k_loop, sizes.generations))
        best_p = jax.tree.map(lambda x: x[None], unravel(state.best_solution))
        fresh = jax.vmap(
            lambda e: mean_returns(env, params, info.max_steps, act, best_p, jax.random.fold_in(k_fresh, e), 1)[0]
        )(jnp.arange(sizes.fresh))
        return jax.lax.cummax(best), mean, fresh

    keys = jax.vmap(lambda r: jax.random.fold_in(jax.random.key(7), r))(jnp.arange(sizes.runs))
    with Timer() as t:
        out = jax.block_until_ready(jax.jit(jax.vmap(run))(keys))
    return (*(np.asarray(o, np.float64) for o in out), t.seconds)


def run_gepnn(env_id: str, sizes: Sizes, folder: pathlib.Path):
    """GEP-NN of the shipped config through ``gepjax.sweep``; ``(result,
    fresh (V, runs, fresh), seconds)``: every run's best over ``fresh``
    episodes through the problem's own fitness (one episode per key)."""
    import jax
    import jax.numpy as jnp

    import gepjax
    from gepjax.experiments.build import eval_params_of
    from gepjax.experiments.config import expand_variants, load_config
    from gepjax.genome import Population
    from gepjax.problems.gymnax import gymnax_task

    cfg = tomllib.loads(_config(env_id).read_text(encoding="utf-8"))
    cfg.update(population=sizes.population, generations=sizes.generations, runs=sizes.runs, episodes=sizes.episodes)
    with Timer() as t:
        res = gepjax.sweep(cfg, out=folder, progress=False, overwrite=True)
    fresh, programs = [], {}
    for v in expand_variants(load_config(folder / "config.toml")):
        c = v.config
        spec = c.spec()
        if spec not in programs:  # one compile per genome layout (the variants differ in traced values)
            task = gymnax_task(spec, c.env, 1, c.discrete_output)

            def score(pop, ev, ep, task=task, spec=spec):
                progs = jax.vmap(gepjax.decode, in_axes=(None, 0, None))(spec, pop, ev)
                key = jax.random.key(12345)
                return jax.vmap(lambda e: task.fitness(progs, jax.random.fold_in(key, e), ep))(jnp.arange(sizes.fresh))

            programs[spec] = jax.jit(score)
        with np.load(folder / f"best_{v.label}.npz") as z:
            genes = jnp.asarray(z["genes"]).reshape((-1,) + z["genes"].shape[-2:])
            weights = jnp.asarray(z["weights"]).reshape((-1,) + z["weights"].shape[-2:])
        ep = c.problem.instances(c)[0].params
        f = programs[spec](Population(genes, weights), eval_params_of(c), ep)
        fresh.append(np.asarray(f, np.float64).T)  # (runs, fresh)
    return res, np.stack(fresh), t.seconds


def compare(out: pathlib.Path, sizes: Sizes, lr: float = LR, sigma: float = SIGMA, log=print) -> dict:
    """Both sides on every environment; write ``classic.csv``/``.md``/``.png``."""
    from gepjax.problems.gymnax import SOLVED_RETURNS

    rows, panels = [], []
    G, R = sizes.generations, sizes.runs
    for env_id in sizes.envs:
        solved = SOLVED_RETURNS[env_id]
        with tempfile.TemporaryDirectory(prefix="peers-classic-") as tmp:
            res, fresh_g, sec_g = run_gepnn(env_id, sizes, pathlib.Path(tmp))
        best_e, mean_e, fresh_e, sec_e = run_open_es(env_id, sizes, lr, sigma)
        sides = [
            (label, res.best_fitness[v, 0], res.mean_fitness[v, 0], fresh_g[v], sec_g / len(res.variants))
            for v, label in enumerate(res.variants)
        ]
        sides.append((f"Open_ES-mlp{HIDDEN}", best_e, mean_e, fresh_e, sec_e))
        series = {}
        for label, best, mean, fresh, sec in sides:
            f = first_success(best, solved - 1e-3)
            k = int((f >= 0).sum())
            env_steps = float(np.abs(mean).sum()) * sizes.population * sizes.episodes
            q = np.quantile(fresh, [0.05, 0.25, 0.5, 0.75, 0.95])
            rows.append(
                [
                    env_id,
                    label,
                    R,
                    k,
                    float(np.median(f[f >= 0])) if k else float("nan"),
                    float(fresh.mean()),
                    *map(float, q),
                    float(np.mean(fresh.mean(axis=1) >= solved - 1e-3)),
                    env_steps / sec,
                    sec,
                ]
            )
            series[f"{label} {k}/{R}"] = (np.arange(G), success_curve(f, G))
        panels.append((f"{env_id}: best reached {solved:g}", "generation", series))
        log(f"classic {env_id}: " + ", ".join(f"{r[1]} {r[3]}/{R} fresh {r[5]:.1f}" for r in rows[-len(sides) :]))
    header = [
        "env",
        "side",
        "runs",
        "runs_reaching_solved",
        "median_first_solved_gen",
        "fresh_mean",
        "fresh_q05",
        "fresh_q25",
        "fresh_median",
        "fresh_q75",
        "fresh_q95",
        "runs_fresh_mean_solved",
        "env_steps_per_s",
        "wall_s",
    ]
    Table(header, rows).write(out, "classic", "GEP-NN against Open_ES on gymnax classic control")
    figure(out / "classic.png", panels)
    return dict(
        table={"header": header, "rows": rows}, lr=lr, sigma=sigma, hidden=HIDDEN, sizes=dataclasses.asdict(sizes)
    )
