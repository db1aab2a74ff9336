"""Every registered problem keeps the task protocol and runs through the
config, the sweep and the results: a new problem is tested by being
registered (the parametrisation is over ``gepjax.task_names()``)."""

import numpy as np
import pytest

import gepjax
from gepjax.experiments import build
from gepjax.experiments.config import Config, ConfigError
from gepjax.testing import check_task

NAMES = gepjax.task_names()


def _config(name, **kw):
    problem = gepjax.make_task(name)
    return Config(task=name, **{**problem.config_example, **kw})


def test_builtin_problems_are_registered():
    assert {"wallfollow", "xor", "multiplexer6", "symreg"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_conformance(name):
    cfg = _config(name)
    inst = build.instances(cfg)
    assert [i.name for i in inst] == list(cfg.rooms)
    assert all(np.isfinite(i.max_fitness) for i in inst)
    check_task(build.build_task(cfg), cfg.spec(), inst[0].params, build.eval_params_of(cfg), pop_size=4)


@pytest.mark.parametrize("name", NAMES)
def test_declaration_drives_the_config(name):
    problem = gepjax.make_task(name)
    cfg = Config(task=name, **{k: v for k, v in problem.config_example.items() if k != "rooms"})
    assert cfg.terminals == tuple(problem.terminals)
    assert cfg.rooms == tuple(problem.default_instances())
    assert cfg.spec().n_outputs == problem.n_outputs
    # one input too many is refused, naming the key
    with pytest.raises(ConfigError) as e:
        _config(name, terminals=list(problem.terminals) + ["zz"])
    assert e.value.key == "terminals"


@pytest.mark.parametrize("name", [n for n in NAMES if n != "wallfollow"])
def test_sweep_runs_every_toy_problem(name, tmp_path):
    """Two generations through the whole runner (the robot's is tested in
    tests/experiments with its own shortened configs)."""
    cfg = _config(name, generations=2, runs=2, chunk=2)
    res = gepjax.sweep(cfg, out=tmp_path / name, progress=False)
    assert res.best_fitness.shape == (1, 1, 2, 2)
    level = gepjax.task.success_level(build.build_task(cfg), build.instances(cfg)[0].max_fitness)
    np.testing.assert_array_equal(res.success[0, 0], res.best_fitness[0, 0].max(axis=-1) >= level)
    assert (tmp_path / name / "summary.json").exists()


def test_unknown_task_names_the_registered_ones():
    with pytest.raises(gepjax.UserError, match="registered: .*wallfollow"):
        gepjax.make_task("no-such-task")
    with pytest.raises(ConfigError, match="task"):
        Config(task="no-such-task")


def test_register_a_problem_by_module_path():
    gepjax.register_task("xor-again", "gepjax.problems.boolean:Xor")
    assert gepjax.make_task("xor-again").terminals == ("a", "b")
