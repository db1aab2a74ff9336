"""The public functions refuse bad arguments in one line naming the
parameter, at the Python boundary: nothing of the checks is traced, so a
jitted step compiles once and holds no check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import evolve
from gepjax.activations import eval_params
from gepjax.errors import SpecError, UserError
from gepjax.genome import GenomeSpec, Population, function_set
from gepjax.operators import DEFAULT_LENGTHS, TransposonLengths, paper_rates
from gepjax.problems import boolean
from gepjax.selection import transform_id
from gepjax.task import Task

SPEC = GenomeSpec(
    head=3,
    n_genes=1,
    functions=function_set("neural"),
    terminals=("a", "b"),
    neural=True,
    weight_array_size=10,
    combine="single",
)
POP = 8


def _count(programs, key, task_params):
    del key, task_params
    return jnp.sum(programs.genes == 0, axis=(1, 2)).astype(jnp.float32)


TASK = Task(fitness=_count, name="count", express=lambda spec, pop, ep: pop)
PARAMS = evolve.EvolveParams(eval=None, rates=paper_rates(SPEC), selection=transform_id("clamp_zero"), task=None)


@pytest.fixture(scope="module")
def state():
    return evolve.init(evolve.run_key(0, 0), SPEC, POP)


def _one_line(e: BaseException, field: str) -> None:
    assert isinstance(e, UserError) and e.field == field and "\n" not in str(e), (type(e), str(e))


@pytest.mark.parametrize("pop_size", [0, -3, 2.5, 1, True, "8", 2**40])
def test_init_refuses_a_bad_pop_size(pop_size):
    with pytest.raises(UserError) as e:
        evolve.init(evolve.run_key(0, 0), SPEC, pop_size)
    _one_line(e.value, "pop_size")


def test_init_refuses_a_spec_that_is_not_one():
    with pytest.raises(UserError) as e:
        evolve.init(evolve.run_key(0, 0), {"head": 3}, POP)
    _one_line(e.value, "spec")


@pytest.mark.parametrize("n", [-2, 0, 2.5, None])
def test_run_refuses_bad_generations(state, n):
    with pytest.raises(UserError) as e:
        evolve.run(state, SPEC, TASK, PARAMS, n)
    _one_line(e.value, "n_generations")


@pytest.mark.parametrize("elitism", [POP, POP + 1, -1, 1.0])
def test_step_refuses_elitism_outside_the_population(state, elitism):
    with pytest.raises(UserError) as e:
        evolve.step(state, SPEC, TASK, PARAMS, elitism=elitism)
    _one_line(e.value, "elitism")


def _with(state, genes=None, weights=None):
    pop = state.population
    return state._replace(
        population=Population(pop.genes if genes is None else genes, pop.weights if weights is None else weights)
    )


def test_step_and_run_refuse_genes_that_do_not_fit_the_spec(state):
    g = np.asarray(state.population.genes)
    bad_tail = g.copy()
    bad_tail[0, 0, SPEC.head] = 0  # a function symbol in the tail
    cases = {
        "float genes": _with(state, genes=g.astype(np.float32)),
        "a gene beyond the symbols": _with(state, genes=np.full_like(g, SPEC.n_symbols)),
        "a negative gene": _with(state, genes=-np.ones_like(g)),
        "a function in the tail": _with(state, genes=bad_tail),
        "a wrong gene length": _with(state, genes=g[..., :-1]),
        "integer weights": _with(state, weights=np.zeros(state.population.weights.shape, np.int32)),
        "NaN weights": _with(state, weights=np.full(state.population.weights.shape, np.nan, np.float32)),
    }
    for what, s in cases.items():
        for call in (lambda: evolve.step(s, SPEC, TASK, PARAMS), lambda: evolve.run(s, SPEC, TASK, PARAMS, 2)):  # noqa: B023
            with pytest.raises(UserError) as e:
                call()
            _one_line(e.value, "state.population")
            assert what and e.value.message


def test_step_refuses_lengths_the_genome_cannot_hold(state):
    with pytest.raises(UserError) as e:
        evolve.step(state, SPEC, TASK, PARAMS, lengths=TransposonLengths(is_lengths=(1000,)))
    _one_line(e.value, "is_lengths")
    with pytest.raises(UserError) as e:
        evolve.step(state, SPEC, TASK, PARAMS, lengths=(1, 2))
    _one_line(e.value, "lengths")


def test_nan_targets_are_refused_before_they_score_every_individual_alike():
    setup = boolean.xor()
    data = setup.params.task._replace(y=jnp.full_like(setup.params.task.y, jnp.nan))
    params = setup.params._replace(task=data)
    state = evolve.init(evolve.run_key(0, 0), setup.spec, setup.pop_size)
    with pytest.raises(UserError) as e:
        evolve.step(state, setup.spec, setup.task, params)
    _one_line(e.value, "params.task.y")
    assert "NaN" in e.value.message
    with pytest.raises(UserError) as e:
        boolean.evolve_setup(setup._replace(params=params), n_runs=2)
    assert e.value.field == "params.task.y"


def test_a_regression_task_checks_its_data_when_built():
    from gepjax.problems import regression

    with pytest.raises(UserError, match="coeffs"):
        regression.polynomial_data(coeffs=(0.0, float("nan")))
    with pytest.raises(UserError, match="overflows float32"):
        regression.polynomial_data(coeffs=(1e39,))
    bad = regression.polynomial_data()._replace(y=jnp.full((20,), jnp.inf))
    with pytest.raises(UserError, match="data.y"):
        regression.symbolic_regression(data=bad)


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(ramp_lambda=1e-300, ramp_eps=1e-300), "ramp_lambda"),
        (dict(ramp_lambda=1e308), "ramp_lambda"),
        (dict(scale_range=(0.0, 1e-45)), "scale_range"),
        (dict(scale_range=(-3e38, 3e38)), "scale_range"),
    ],
)
def test_evaluation_parameters_are_checked_in_float32(kw, field):
    with pytest.raises(SpecError) as e:
        eval_params("ramp", **kw)
    assert e.value.field == field


def test_a_weight_range_is_checked_in_float32():
    for bad in ((-1e308, 1e308), (1.0, 1.00000001), (-3e38, 3e38)):
        with pytest.raises(SpecError) as e:
            GenomeSpec(
                head=2, n_genes=1, functions=function_set("neural"), terminals=("a",), neural=True, weight_range=bad
            )
        assert e.value.field == "weight_range"


def test_the_checks_are_not_traced_and_the_step_compiles_once(state):
    """Inside a user's jit the arguments are tracers: the value checks step
    aside, the traced program is the bare jitted step (one call, no check
    op), and repeated calls reuse one compiled program."""
    jaxpr = jax.make_jaxpr(lambda s: evolve.step(s, SPEC, TASK, PARAMS))(state)
    assert [e.primitive.name for e in jaxpr.jaxpr.eqns] == ["jit"] or [e.primitive.name for e in jaxpr.jaxpr.eqns] == [
        "pjit"
    ], jaxpr.jaxpr.eqns
    traced = jax.jit(lambda s: evolve.step(s, SPEC, TASK, PARAMS)[0])
    s, _m = evolve.step(traced(state), SPEC, TASK, PARAMS)
    before = evolve._step_jit._cache_size()
    for _ in range(3):
        s, _m = evolve.step(s, SPEC, TASK, PARAMS)
    assert evolve._step_jit._cache_size() == before  # one compiled step for every call
    vm = jax.vmap(lambda k: evolve.init(k, SPEC, POP))(evolve.run_keys(0, 3))
    out, m = jax.vmap(lambda x: evolve.run(x, SPEC, TASK, PARAMS, 2))(vm)  # tracers: values unchecked, no error
    assert m.best.shape == (3, 2)
    assert DEFAULT_LENGTHS.check(SPEC) is DEFAULT_LENGTHS


@pytest.mark.parametrize("key", ["x", 0, None])
def test_init_refuses_what_is_not_one_key(key):
    with pytest.raises(UserError) as e:
        evolve.init(key, SPEC, POP)
    _one_line(e.value, "key")
    with pytest.raises(UserError) as e:
        evolve.init(evolve.run_keys(0, 2), SPEC, POP)  # two keys: vmap init over them
    _one_line(e.value, "key")


@pytest.mark.parametrize(
    "seed, run, field", [(-5, 0, "seed"), (2**64, 0, "seed"), (1.5, 0, "seed"), (0, -1, "run"), (0, 2.0, "run")]
)
def test_run_key_refuses_seeds_and_runs_out_of_range(seed, run, field):
    with pytest.raises(UserError) as e:
        evolve.run_key(seed, run)
    _one_line(e.value, field)


def test_a_boolean_setting_is_named():
    with pytest.raises(UserError) as e:
        boolean.multiplexer6(setting="nope")
    _one_line(e.value, "setting")
