"""GEP-NN against evolution strategies (evosax) on the wall-following robot.

GEP-NN: the ramp and linear variants of ``configs/table4.toml`` (Table III
settings) through ``gepjax.sweep``.  ES: evosax's ``Open_ES``, ``CMA_ES``
and ``SNES`` training a fixed policy on ``sims.wallfollow.WallFollowEnv``
(the same simulator settings: 1000 steps, every-step sensing, swept
collisions, no noise): ``mlp`` has one tanh hidden layer, as wide as makes
its parameter count closest to the GEP-NN chromosome's weights and
thresholds (Dw and Dt of both genes); ``linear`` has none; outputs are
``tanh`` scaled to ``max_wheel_speed``.  Fitness on both sides is the
episode return from the map's start (equation 8 of "Evolving Robotic
Neuro-Controllers Using Gene Expression Programming"); success is the
room's maximum (the one rule of ``gepjax.task.success_level``).

Each ES gets a small grid of (learning rate, noise scale) on env1 with
``tune_seeds`` seeds, scored by the mean best return; the best point is then
fixed.  gepjax keeps the paper's settings.  Every run's best (and the ES's
final mean) is then rolled out through the same environment from 10
random wall-adjacent starts of its training room and from the map's start
of 50 held-out generated rooms (``configs/generalisation.toml``'s
``generated:100-149``), with the starts of ``gepjax evaluate``
(``controllers.start_poses``, seed 0).
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import tempfile

import numpy as np

from benchmarks.peers.common import Table, Timer, figure, first_success, fisher, success_curve, wilson

ES_NAMES = ("Open_ES", "CMA_ES", "SNES")
GEPNN = ("gepnn-ramp", "gepnn-linear")
TEST_ROOMS = "generated:100-149"
SUCCESS_TOL = 1e-3
# The policies' wheel range, m/s: the simulator leaves speeds unclipped
# (max_wheel_speed = inf), and GEP-NN ramp's outputs are bounded by the
# ramp's level lambda = 2 (Table III), so that is the range the ES gets.
WHEEL_SPEED = 2.0

# (learning rate, noise scale) grids, an n x n grid takes the first n of
# each axis.  evosax's defaults: Open_ES sgd 1e-3 (last here: at 1e-3 the
# mean moves by about 1e-3 / sigma per generation), std 1.0; SNES sgd 1.0,
# std_init 1.0; CMA_ES c_mean 1.0, std_init 1.0.
GRIDS = {
    "Open_ES": ((0.05, 0.01, 1e-3), (1.0, 0.3, 0.1)),
    "CMA_ES": ((1.0, 0.5, 0.25), (1.0, 0.3, 0.1)),
    "SNES": ((1.0, 0.5, 0.25), (1.0, 0.3, 0.1)),
}


@dataclasses.dataclass
class Sizes:
    population: int = 100
    generations: int = 500
    runs: int = 20
    rooms: tuple[str, ...] = ("env1", "env2")
    steps: int = 1000
    tune_seeds: int = 5
    tune_generations: int = 100
    tune_grid: int = 3  # an n x n grid per ES from GRIDS (0: no tuning, the first point)
    strategies: tuple[str, ...] = ES_NAMES
    archs: tuple[str, ...] = ("mlp", "linear")
    test_rooms: str = TEST_ROOMS
    starts: int = 10


def gepnn_param_count() -> int:
    """Weights and thresholds a table4 GEP-NN chromosome holds (Dw + Dt of every gene)."""
    from gepjax.experiments.config import load_config

    spec = load_config(_table4()).spec()
    return spec.n_genes * (spec.dw_len + spec.dt_len)


def hidden_width() -> int:
    """The hidden width whose MLP (8 inputs, 2 outputs, biases) has the
    parameter count closest to :func:`gepnn_param_count`."""
    n = gepnn_param_count()
    return min(range(1, 33), key=lambda h: abs(8 * h + h + 2 * h + 2 - n))


def _table4() -> pathlib.Path:
    return pathlib.Path(__file__).resolve().parents[2] / "configs" / "table4.toml"


# --------------------------------------------------------------------------- policies


def template(hidden: int):
    import jax.numpy as jnp

    if hidden == 0:
        return {"w": jnp.zeros((8, 2)), "b": jnp.zeros(2)}
    return {"w1": jnp.zeros((8, hidden)), "b1": jnp.zeros(hidden), "w2": jnp.zeros((hidden, 2)), "b2": jnp.zeros(2)}


def act(policy, obs, vmax):
    """Wheel speeds (m/s) of a policy pytree for readings ``obs (8,)``."""
    import jax.numpy as jnp

    if "w" in policy:
        return vmax * jnp.tanh(obs @ policy["w"] + policy["b"])
    h = jnp.tanh(obs @ policy["w1"] + policy["b1"])
    return vmax * jnp.tanh(h @ policy["w2"] + policy["b2"])


def episode(env, params, steps: int, policy_fn):
    """The return of one episode of ``policy_fn(obs) -> action`` (no noise:
    the reset key is unused)."""
    import jax

    obs, state = env.reset_env(jax.random.key(0), params)

    def body(carry, _):
        obs, state, ret = carry
        obs, state, r, _, _ = env.step_env(jax.random.key(0), state, policy_fn(obs), params)
        return (obs, state, ret + r), None

    (_, _, ret), _ = jax.lax.scan(body, (obs, state, 0.0), None, length=steps)
    return ret


# --------------------------------------------------------------------------- ES runs


def strategy(name: str, hidden: int, population: int, sigma: float = 1.0):
    """evosax's strategy with its defaults; the learning rate (Open_ES and
    SNES: their sgd's, through ``optax.inject_hyperparams``, which computes
    the same updates, so that it can be traced) and the noise scale are set
    per run by :func:`es_program`.  Open_ES's noise scale is a constant
    schedule, fixed here (``sigma``)."""
    import evosax.algorithms as ea
    import optax

    tpl = template(hidden)
    if name == "Open_ES":
        return ea.Open_ES(
            population,
            tpl,
            optimizer=optax.inject_hyperparams(optax.sgd)(learning_rate=1e-3),
            std_schedule=optax.constant_schedule(sigma),
        )
    if name == "SNES":
        return ea.SNES(population, tpl, optimizer=optax.inject_hyperparams(optax.sgd)(learning_rate=1.0))
    if name == "CMA_ES":
        return ea.CMA_ES(population, tpl)
    raise ValueError(f"unknown strategy {name!r}; one of {ES_NAMES}")


def _start(name, es, key, hidden, lr, sigma):
    import jax.numpy as jnp

    params = es.default_params
    if name == "SNES":
        params = params.replace(std_init=jnp.asarray(sigma, jnp.float32))
    if name == "CMA_ES":
        params = params.replace(std_init=jnp.asarray(sigma, jnp.float32), c_mean=jnp.asarray(lr, jnp.float32))
    state = es.init(key, template(hidden), params)
    if name in ("Open_ES", "SNES"):
        opt = state.opt_state
        hyper = dict(opt.hyperparams, learning_rate=jnp.asarray(lr, opt.hyperparams["learning_rate"].dtype))
        state = state.replace(opt_state=opt._replace(hyperparams=hyper))
    return state, params


def es_program(name: str, env, env_params, es, hidden: int, generations: int, steps: int):
    """A jitted ``(keys, lrs, sigmas) (B,) -> (best (B, G), best_solution
    (B, D), mean (B, D))``: one ES run per key, vmapped; fitness is the
    negated return (evosax minimises)."""
    import jax
    import jax.numpy as jnp

    vmax = WHEEL_SPEED

    def ret(policy):
        return episode(env, env_params, steps, lambda o: act(policy, o, vmax))

    def run(key, lr, sigma):
        k_init, k_loop = jax.random.split(key)
        state, params = _start(name, es, k_init, hidden, lr, sigma)

        def gen(state, k):
            k_ask, k_tell = jax.random.split(k)
            pop, state = es.ask(k_ask, state, params)
            r = jax.vmap(ret)(pop)
            state, _ = es.tell(k_tell, pop, -r, state, params)
            return state, jnp.max(r)

        state, best = jax.lax.scan(gen, state, jax.random.split(k_loop, generations))
        return jax.lax.cummax(best), state.best_solution, state.mean

    # shard_map, as gepjax's sweep: each device runs its share of the runs.
    from jax.sharding import Mesh, PartitionSpec

    mesh = Mesh(np.array(devices(name)), ("b",))
    b = PartitionSpec("b")
    return jax.jit(jax.shard_map(jax.vmap(run), mesh=mesh, in_specs=(b, b, b), out_specs=(b, b, b), check_vma=False))


def devices(name: str):
    """The devices an ES is sharded over: all, except for CMA_ES, whose
    eigendecomposition hung on two XLA:CPU host devices (one device then)."""
    import jax

    return jax.devices()[:1] if name == "CMA_ES" and jax.devices()[0].platform == "cpu" else jax.devices()


def _batch(name, seeds, lrs, sigmas):
    """Keys and hyper-parameters of a batch of runs, padded to a multiple of
    the device count and sharded over the devices (as gepjax's sweep
    shards its runs); returns the arrays and the true length."""
    import jax
    import jax.numpy as jnp
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    n = len(seeds)
    devs = devices(name)
    m = -(-n // len(devs)) * len(devs)
    pad = lambda v: list(v) + [v[-1]] * (m - n)  # noqa: E731
    keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(0), s))(jnp.asarray(pad(seeds)))
    arrs = (keys, jnp.asarray(pad(lrs), jnp.float32), jnp.asarray(pad(sigmas), jnp.float32))
    if len(devs) > 1:
        sh = NamedSharding(Mesh(np.array(devs), ("b",)), PartitionSpec("b"))
        arrs = tuple(jax.device_put(a, sh) for a in arrs)
    return arrs, n


def run_es(name, hidden, room, sizes: Sizes, seeds, lrs, sigmas, generations):
    """ES runs (one per seed) in ``room``; ``(best (n, G), best_solution,
    mean, seconds)``; Open_ES compiles once per noise scale."""
    import jax

    from sims.wallfollow import make_env

    env, params = make_env(room, steps=sizes.steps)
    groups = sorted(set(sigmas)) if name == "Open_ES" else [None]
    out = [None] * len(seeds)
    with Timer() as t:
        for sg in groups:
            idx = [i for i in range(len(seeds)) if sg is None or sigmas[i] == sg]
            es = strategy(name, hidden, sizes.population, sg if sg is not None else 1.0)
            f = es_program(name, env, params, es, hidden, generations, sizes.steps)
            arrs, n = _batch(name, [seeds[i] for i in idx], [lrs[i] for i in idx], [sigmas[i] for i in idx])
            res = [np.asarray(a)[:n] for a in jax.block_until_ready(f(*arrs))]
            for j, i in enumerate(idx):
                out[i] = tuple(r[j] for r in res)
    best, sol, mean = (np.stack([o[k] for o in out]) for k in range(3))
    return best.astype(np.float64), sol, mean, t.seconds


def tune(sizes: Sizes, hidden: int, log=print) -> tuple[dict, list]:
    """Each ES's grid point with the best mean final return over
    ``tune_seeds`` runs in the first room (seeds 1000+; the comparison uses
    0..runs-1)."""
    import itertools

    chosen, rows = {}, []
    for name in sizes.strategies:
        if sizes.tune_grid == 0:
            chosen[name] = (GRIDS[name][0][0], GRIDS[name][1][0])
            continue
        pts = list(itertools.product(*(axis[: sizes.tune_grid] for axis in GRIDS[name])))
        seeds = [1000 + s for _ in pts for s in range(sizes.tune_seeds)]
        lrs = [lr for lr, _ in pts for _ in range(sizes.tune_seeds)]
        sgs = [sg for _, sg in pts for _ in range(sizes.tune_seeds)]
        best, _, _, sec = run_es(name, hidden, sizes.rooms[0], sizes, seeds, lrs, sgs, sizes.tune_generations)
        final = best[:, -1].reshape(len(pts), sizes.tune_seeds)
        scores = final.mean(axis=1)
        k = int(np.argmax(scores))
        chosen[name] = pts[k]
        for (lr, sg), sc, f in zip(pts, scores, final):
            rows.append([name, lr, sg, float(sc), float(np.min(f)), float(np.max(f)), bool((lr, sg) == pts[k])])
        log(f"es tune {name}: lr={pts[k][0]}, sigma={pts[k][1]} (mean best {scores[k]:.1f}; {sec:.0f} s)")
    return chosen, rows


# --------------------------------------------------------------------------- GEP-NN


def run_gepnn(sizes: Sizes, folder: pathlib.Path):
    """GEP-NN ramp and linear of configs/table4.toml through ``gepjax.sweep``
    (results written to ``folder`` for ``gepjax evaluate``)."""
    import tomllib

    import gepjax

    cfg = tomllib.loads(_table4().read_text(encoding="utf-8"))
    cfg["variants"] = [v for v in cfg["variants"] if v["label"] in GEPNN]
    cfg.update(
        name="peers-gepnn",
        rooms=list(sizes.rooms),
        runs=sizes.runs,
        generations=sizes.generations,
        population=sizes.population,
        seconds=sizes.steps * 0.05,
        chunk=min(50, sizes.generations),
    )
    with Timer() as t:
        res = gepjax.sweep(cfg, out=folder, progress=False, overwrite=True)
    return res, t.seconds


# --------------------------------------------------------------------------- evaluation


def _rooms(names):
    from gepjax.problems.wallfollow.task import named_rooms
    from sims.wallfollow import stack_rooms

    named = named_rooms(list(names), "room")
    labels, objs = [n.name for n in named], [n.room for n in named]
    grid = (max(r.shape[0] for r in objs), max(r.shape[1] for r in objs))
    return labels, objs, stack_rooms(objs, None, grid)


def es_evaluate(hidden: int, flats: np.ndarray, room_names, start: str, starts: int, steps: int) -> np.ndarray:
    """``(C, R, K)`` normalised return (over the room's maximum) of flat ES
    policies through ``WallFollowEnv``, from ``gepjax evaluate``'s starts."""
    import jax.numpy as jnp

    from gepjax.problems.wallfollow.controllers import start_poses

    _, objs, stacked = _rooms(room_names)
    poses = jnp.asarray(np.stack([start_poses(r, start, starts, 0) for r in objs]), jnp.float32)
    fit = np.asarray(_es_rollouts(hidden, steps)(jnp.asarray(flats, jnp.float32), stacked, poses), np.float64)
    return fit / np.array([r.max_fitness for r in objs], np.float64)[None, :, None]


@functools.lru_cache(maxsize=None)
def _es_rollouts(hidden: int, steps: int):
    """The jitted ``(flats (C, D), rooms (R, ...), poses (R, K, 3)) -> (C, R,
    K)`` returns (one compile per shape)."""
    import jax
    from jax.flatten_util import ravel_pytree

    from sims.wallfollow import make_env

    env, base = make_env("env1", steps=steps)
    unravel = ravel_pytree(template(hidden))[1]

    def one(flat, room, pose):
        p = base.replace(room=room._replace(start=pose))
        return episode(env, p, steps, lambda o: act(unravel(flat), o, WHEEL_SPEED))

    return jax.jit(jax.vmap(jax.vmap(jax.vmap(one, (None, None, 0)), (None, 0, 0)), (0, None, None)))


def gepnn_evaluate(folder: pathlib.Path, room_names, start: str, starts: int) -> np.ndarray:
    """``(C, R, K)`` normalised fitness of every run's best of a results
    folder, through ``gepjax evaluate``'s path (in-process); controllers
    in (variant, room, run) order."""
    from gepjax.experiments.evaluate import evaluate, load_controllers

    ev = evaluate(load_controllers(folder, all=True), list(room_names), start=start, starts=starts, seed=0)
    ro = ev.rollouts
    return np.asarray(ro.fitness, np.float64) / ro.max_fitness[None, :, None]


# --------------------------------------------------------------------------- the comparison


def compare(out: pathlib.Path, sizes: Sizes, log=print) -> dict:
    """Tune, run both sides, evaluate; write ``es.csv``/``.md``/``.png`` and
    ``es-tuning.csv``/``.md``; return the summary."""
    from sims.wallfollow import load_room

    hidden = hidden_width()
    archs = {"mlp": hidden, "linear": 0}
    chosen, tune_rows = tune(sizes, hidden, log)
    G, P, R = sizes.generations, sizes.population, sizes.runs
    steps_per_gen = P * sizes.steps
    sides = {}  # label -> dict(room -> record)
    with tempfile.TemporaryDirectory(prefix="peers-gepnn-") as tmp:
        res, sec = run_gepnn(sizes, pathlib.Path(tmp))
        gen_fit = gepnn_evaluate(pathlib.Path(tmp), [sizes.test_rooms], "map", 1)
        start_fit = gepnn_evaluate(pathlib.Path(tmp), list(sizes.rooms), "random", sizes.starts)
    log(f"es gepnn: {sec:.0f} s")
    for v, label in enumerate(res.variants):
        sides[label] = {}
        for r, room in enumerate(res.rooms):
            c = slice((v * len(res.rooms) + r) * R, (v * len(res.rooms) + r + 1) * R)
            sides[label][room] = dict(
                best=res.best_fitness[v, r],
                seconds=sec / (len(res.variants) * len(res.rooms)),
                shared_seconds=True,
                gen=gen_fit[c, :, 0],
                starts=start_fit[c, r, :],
                mean_starts=None,
            )
    for name in sizes.strategies:
        lr, sg = chosen[name]
        for arch, h in ((a, archs[a]) for a in sizes.archs):
            label = f"{name}-{arch}"
            sides[label] = {}
            for room in sizes.rooms:
                best, sol, mean, s = run_es(name, h, room, sizes, list(range(R)), [lr] * R, [sg] * R, G)
                both = es_evaluate(h, np.concatenate([sol, mean]), [room], "random", sizes.starts, sizes.steps)
                sides[label][room] = dict(
                    best=best,
                    seconds=s,
                    shared_seconds=False,
                    gen=es_evaluate(h, sol, [sizes.test_rooms], "map", 1, sizes.steps)[:, :, 0],
                    starts=both[:R, 0],
                    mean_starts=both[R:, 0],
                )
                log(f"es {label}/{room}: {s:.0f} s, best {np.median(best[:, -1]):.1f}")
    rows, panels = [], []
    for room in sizes.rooms:
        level = float(load_room(room).max_fitness) - SUCCESS_TOL
        ref = first_success(sides[GEPNN[0]][room]["best"], level)
        k_ref = int((ref >= 0).sum())
        series_g, series_s = {}, {}
        for label, per_room in sides.items():
            d = per_room[room]
            f = first_success(d["best"], level)
            k = int((f >= 0).sum())
            lo, hi = wilson(k, R)
            steps = G * R * steps_per_gen
            ms = d["mean_starts"]
            rows.append(
                [
                    room,
                    label,
                    R,
                    k,
                    k / R,
                    lo,
                    hi,
                    fisher(k, R, k_ref, R),
                    float(np.median(f[f >= 0])) if k else float("nan"),
                    float(np.median(d["best"][:, -1])),
                    float(np.mean(d["starts"])),
                    float(np.mean(d["starts"] >= 1 - 1e-6)),
                    float(np.mean(ms)) if ms is not None else float("nan"),
                    float(np.mean(d["gen"])),
                    float(np.mean(d["gen"] >= 1 - 1e-6)),
                    steps / d["seconds"],
                    d["seconds"],
                ]
            )
            curve = success_curve(f, G)
            series_g[f"{label} {k}/{R}"] = (np.arange(G), curve)
            series_s[f"{label}"] = ((np.arange(G) + 1) * float(steps_per_gen), curve)
        panels += [
            (f"{room}: success by generation", "generation", series_g),
            (f"{room}: success by robot-steps", "robot-steps consumed", series_s),
        ]
    header = [
        "room",
        "side",
        "runs",
        "successes",
        "rate",
        "wilson_lo",
        "wilson_hi",
        f"fisher_p_vs_{GEPNN[0]}",
        "median_first_success_gen",
        "median_final_best",
        "best_10_starts_norm",
        "best_10_starts_reached",
        "es_mean_10_starts_norm",
        "heldout_50_norm",
        "heldout_50_reached",
        "robot_steps_per_s",
        "wall_s",
    ]
    Table(header, rows).write(out, "es", "GEP-NN against evolution strategies on the robot")
    Table(["strategy", "lr", "sigma", "mean_best", "min_best", "max_best", "chosen"], tune_rows).write(
        out,
        "es-tuning",
        f"ES tuning grid ({sizes.rooms[0]}, {sizes.tune_seeds} seeds, {sizes.tune_generations} "
        "generations, mlp policy)",
    )
    figure(out / "es.png", panels)
    return dict(
        hidden=hidden,
        gepnn_params=gepnn_param_count(),
        chosen={k: list(v) for k, v in chosen.items()},
        wheel_speed=WHEEL_SPEED,
        table={"header": header, "rows": rows},
        tuning=tune_rows,
        sizes=dataclasses.asdict(sizes),
        gepnn_seconds=sec,
    )
