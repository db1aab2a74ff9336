"""The robot's research options end to end, through the config: sensing
rate and schedule, collision rule, sensor and motor noise (reproducible,
different per individual, trial and run key), and the renamed
``sensor_period``.  Truth: the simulator's own ``rollout`` called directly
with the masks and keys the options should produce."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import evolve
from gepjax.experiments import build
from gepjax.experiments import sweep as sweeps
from gepjax.experiments.config import ConfigError, loads_config
from gepjax.genome import Population
from gepjax.problems.wallfollow import reports
from gepjax.problems.wallfollow import task as wt
from gepjax.program import decode

SMALL = 'seconds = 1.0\npopulation = 8\nrooms = ["env2"]\n'
POP = 12


def _population(cfg, seed=3):
    return evolve._init(jax.random.key(seed), cfg.spec(), POP).population


def _task_fitness(cfg, pop, key):
    task = build.build_task(cfg)
    ep = build.evolve_params(cfg, build.instances(cfg)[0].params)
    return np.asarray(jax.jit(lambda p, e, k: evolve.evaluate_fitness(cfg.spec(), task, p, e, k))(pop, ep, key))


def _direct(cfg, pop, keys=None):
    """Fitness by calling the simulator's rollout per individual, with the
    config's mask, collision rule and noise levels (keys ``(POP, ...)``)."""
    from sims.wallfollow import load_room, rollout, sensor_schedule, sim_params

    spec = cfg.spec()
    room = load_room("env2").arrays(None)
    sim = sim_params(sensor_noise=cfg.sensor_noise, motor_noise=cfg.motor_noise)
    steps = wt.n_steps(cfg)
    mask = jnp.asarray(sensor_schedule(steps, cfg.dt, cfg.sensor_hz, cfg.sensor_schedule))
    progs = jax.vmap(decode, in_axes=(None, 0, None))(spec, pop, build.eval_params_of(cfg))
    ctrl = wt.controller_for(spec)

    def one(p, k):
        return rollout(ctrl, p, room, sim, steps, sensor_mask=mask, key=k, collision=cfg.collision).fitness

    if keys is None:
        return np.asarray(jax.jit(jax.vmap(lambda p: one(p, None)))(progs))
    return np.asarray(jax.jit(jax.vmap(one))(progs, keys))


def test_sensor_period_gets_one_line_naming_both_new_fields():
    for text in ("sensor_period = 2\n", '[[variants]]\nlabel = "a"\nsensor_period = 2\n'):
        with pytest.raises(ConfigError) as e:
            loads_config(text)
        msg = str(e.value)
        assert "\n" not in msg and e.value.key.endswith("sensor_period")
        assert "sensor_hz" in msg and "sensor_schedule" in msg


@pytest.mark.parametrize(
    "text, key",
    [
        ('sensor_hz = "fast"', "sensor_hz"),
        ("sensor_hz = 0", "sensor_hz"),
        ('collision = "bounce"', "collision"),
        ('sensor_schedule = "odd"', "sensor_schedule"),
        ("sensor_noise = -0.1", "sensor_noise"),
        ("noise_trials = 0", "noise_trials"),
        ('train_on = "some"', "train_on"),
        ('room_fitness = "max"', "room_fitness"),
        ("test_rooms = [3]", "test_rooms"),
        ("test_starts = -1", "test_starts"),
    ],
)
def test_bad_option_values_name_the_field(text, key):
    with pytest.raises(ConfigError) as e:
        loads_config(text + "\n")
    assert e.value.key == key and "\n" not in str(e.value)


def test_defaults_are_the_noise_free_task_of_before():
    cfg = loads_config(SMALL)
    assert (cfg.sensor_hz, cfg.collision, cfg.sensor_noise, cfg.motor_noise, cfg.train_on) == (
        "every_step",
        "swept",
        0.0,
        0.0,
        "each",
    )
    # the same cached Task object (hence program) as the plain noise-free task
    assert build.build_task(cfg) is wt.wallfollow_task(cfg.spec(), wt.n_steps(cfg), 1, "swept", False, 1, None, None)
    assert build.instances(cfg)[0].params.room_valid is None


def test_sensing_and_collision_options_reach_the_rollout():
    cfg = loads_config(SMALL + 'sensor_hz = 3\nsensor_schedule = "simbad"\ncollision = "predicted"\n')
    pop = _population(cfg)
    got = _task_fitness(cfg, pop, jax.random.key(0))
    np.testing.assert_array_equal(got, _direct(cfg, pop))
    plain = _task_fitness(loads_config(SMALL), pop, jax.random.key(0))
    assert not np.array_equal(got, plain), "3 Hz sensing and the predicted collision changed nothing"


def test_noise_keys_fold_individual_then_trial():
    cfg = loads_config(SMALL + "sensor_noise = 0.05\nmotor_noise = 0.1\nnoise_trials = 2\n")
    pop = _population(cfg)
    key = jax.random.key(7)
    got = _task_fitness(cfg, pop, key)
    trials = [
        _direct(cfg, pop, jax.vmap(lambda i: jax.random.fold_in(jax.random.fold_in(key, i), t))(jnp.arange(POP)))  # noqa: B023
        for t in range(2)
    ]
    np.testing.assert_allclose(got, (trials[0] + trials[1]) / 2, rtol=1e-6)
    assert np.any(trials[0] != trials[1]), "two trials drew the same noise"
    other = _task_fitness(cfg, pop, jax.random.key(8))
    assert np.any(other != got), "another run's key drew the same noise"
    np.testing.assert_array_equal(_task_fitness(cfg, pop, key), got)


@pytest.fixture(scope="module")
def noisy_sweep(tmp_path_factory):
    cfg = loads_config(
        'seconds = 0.5\npopulation = 6\nruns = 2\ngenerations = 2\nchunk = 2\nrooms = ["env1"]\n'
        "sensor_noise = 0.05\nmotor_noise = 0.05\n"
    )
    out = tmp_path_factory.mktemp("noisy")
    two = sweeps.sweep(cfg, progress=False, out=out, devices=jax.devices()[:2])
    return cfg, out, two


def test_noise_is_reproducible_on_one_and_two_devices(noisy_sweep):
    assert len(jax.devices()) >= 2
    cfg, _, two = noisy_sweep
    one = sweeps.sweep(cfg, progress=False, devices=jax.devices()[:1])
    np.testing.assert_array_equal(one.best_fitness, two.best_fitness)
    np.testing.assert_array_equal(one.mean_fitness, two.mean_fitness)


def test_robustness_trials_come_from_their_own_stream(noisy_sweep):
    cfg, out, res = noisy_sweep
    paths = reports.robustness(res, out, trials=4)
    assert [p.name for p in paths] == ["robustness.csv", "robustness.md"]
    rows = (out / "robustness.csv").read_text().splitlines()
    assert len(rows) == 1 + res.n_runs and rows[0].startswith("variant,room,run,evolved_success")
    arr = np.load(next(out.glob("best_*.npz")))
    fit = reports.trial_fitness(cfg, arr["genes"][0], arr["weights"][0], 0, 4)
    assert fit.shape == (4, res.n_runs)
    np.testing.assert_array_equal(fit, reports.trial_fitness(cfg, arr["genes"][0], arr["weights"][0], 0, 4))
    # trial t of run k: fold_in(fold_in(robustness_key, k), t), not the run's own key
    from sims.wallfollow import load_room, rollout, sim_params

    spec = cfg.spec()
    prog = decode(
        spec, Population(jnp.asarray(arr["genes"][0, 1]), jnp.asarray(arr["weights"][0, 1])), build.eval_params_of(cfg)
    )
    k = jax.random.fold_in(jax.random.fold_in(reports.robustness_key(cfg.seed, 0), 1), 2)
    want = rollout(
        wt.controller_for(spec),
        prog,
        load_room("env1").arrays(None),
        sim_params(sensor_noise=0.05, motor_noise=0.05),
        wt.n_steps(cfg),
        key=k,
    ).fitness
    assert float(fit[2, 1]) == float(want)


def test_generalisation_of_every_run_through_the_evaluation(noisy_sweep):
    cfg, out, res = noisy_sweep
    before = {f: (out / f).read_bytes() for f in ("summary.json", "success.md")}
    text = (out / "config.toml").read_text()
    assert "\ntest_rooms = []\n" in text and "\ntest_starts = 10\n" in text
    (out / "config.toml").write_text(
        text.replace("\ntest_rooms = []\n", '\ntest_rooms = ["env2"]\n').replace(
            "\ntest_starts = 10\n", "\ntest_starts = 1\n"
        )
    )
    try:
        paths = reports.generalisation(res, out)
    finally:
        (out / "config.toml").write_text(text)
    assert [p.name for p in paths] == ["generalisation.csv", "generalisation.md"]
    import csv

    with open(out / "generalisation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == res.n_runs * (1 + 1)  # per run: the map's start, then one random start
    assert [r["start"] for r in rows[:2]] == ["map", "random:0"]
    assert {r["test_room"] for r in rows} == {"env2"} and {r["wall_adjacent"] for r in rows} == {"76"}
    md = (out / "generalisation.md").read_text()
    for kind, n in (("map", res.n_runs), ("random", res.n_runs)):
        cov = [int(r["covered"]) / 76 for r in rows if (r["start"] == "map") == (kind == "map")]
        assert f"| env2 | {kind} | {n} | {np.mean(cov):.3f} |" in md
    assert {f: (out / f).read_bytes() for f in before} == before
