"""The generational loop: state, elitism, scan, vmapped runs, seeding,
no retracing.  The task here scores genomes directly (a "OneMax" over
symbols: how many positions hold the lowest value their domain allows), so
these tests need no decoder and isolate the loop itself."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import evolve
from gepjax.genome import GenomeSpec, function_set, random_population
from gepjax.operators import DEFAULT_LENGTHS, paper_rates
from gepjax.selection import transform_id
from gepjax.task import Task, succeeded

# the paper's GEP-NN layout (chromosome length 74)
SPEC = GenomeSpec(
    head=4,
    n_genes=2,
    functions=function_set("neural"),
    terminals=("F", "FL", "L", "BL", "B", "BR", "R", "FR"),
    neural=True,
    has_dt=True,
    weight_array_size=100,
)
LOW = np.asarray(SPEC.position_bounds()[0])


def _onemax(programs, key, task_params):
    del key, task_params
    genes = programs.genes  # express = identity: the population itself
    return jnp.sum(genes == jnp.asarray(LOW), axis=(1, 2)).astype(jnp.float32)


def _onemax_nan(programs, key, task_params):
    f = _onemax(programs, key, task_params)
    return jnp.where(programs.genes[:, 0, 0] == 0, jnp.nan, f)  # some individuals are NaN


ONEMAX = Task(fitness=_onemax, max_fitness=float(SPEC.chromosome_len), name="onemax", express=lambda spec, pop, ep: pop)
ONEMAX_NAN = Task(fitness=_onemax_nan, name="onemax_nan", express=lambda spec, pop, ep: pop)
PARAMS = evolve.EvolveParams(eval=None, rates=paper_rates(SPEC), selection=transform_id("clamp_zero"), task=None)
POP, RUNS, GENS = 100, 20, 30


def _evaluated_init(key, task=ONEMAX):
    """The evaluated generation 0 of a run: ``init`` then the first ``step``."""
    return evolve.step(evolve.init(key, SPEC, POP), SPEC, task, PARAMS)[0]


@pytest.fixture(scope="module")
def raw0():
    return jax.vmap(lambda k: evolve.init(k, SPEC, POP))(evolve.run_keys(7, RUNS))


@pytest.fixture(scope="module")
def states0(raw0):
    return jax.vmap(lambda s: evolve.step(s, SPEC, ONEMAX, PARAMS)[0])(raw0)


@pytest.fixture(scope="module")
def history(states0):
    return jax.vmap(lambda s: evolve.run(s, SPEC, ONEMAX, PARAMS, GENS))(states0)


def test_init_state(raw0, states0):
    r = raw0  # init: a random population, not yet evaluated
    chex.assert_shape(r.population.genes, (RUNS, POP, SPEC.n_genes, SPEC.gene_len))
    chex.assert_shape(r.population.weights, (RUNS, POP, SPEC.n_genes, 100))
    chex.assert_shape(r.fitness, (RUNS, POP))
    assert (np.asarray(r.generation) == -1).all()
    assert np.isneginf(np.asarray(r.fitness)).all() and np.isneginf(np.asarray(r.best_fitness)).all()
    s = states0  # after the first step: generation 0, evaluated as it is
    np.testing.assert_array_equal(s.population.genes, r.population.genes)
    np.testing.assert_array_equal(s.population.weights, r.population.weights)
    chex.assert_shape(s.population.genes, (RUNS, POP, SPEC.n_genes, SPEC.gene_len))
    chex.assert_shape(s.population.weights, (RUNS, POP, SPEC.n_genes, 100))
    chex.assert_shape(s.fitness, (RUNS, POP))
    assert s.population.genes.dtype == jnp.int32 and s.fitness.dtype == jnp.float32
    assert (np.asarray(s.generation) == 0).all()
    np.testing.assert_array_equal(s.best_fitness, s.fitness.max(axis=1))
    assert set(evolve.State._fields) == {
        "population",
        "fitness",
        "key",
        "generation",
        "best_genes",
        "best_weights",
        "best_fitness",
    }


def test_run_metrics_and_progress(history):
    final, m = history
    chex.assert_shape(m.best, (RUNS, GENS))
    chex.assert_shape(m.best_genes, (RUNS, GENS, SPEC.n_genes, SPEC.gene_len))
    assert (np.asarray(final.generation) == GENS).all()
    best, so_far, mean = (np.asarray(x) for x in (m.best, m.best_so_far, m.mean))
    # elitism 1 on a deterministic task: the generation's best never drops
    assert (np.diff(best, axis=1) >= 0).all()
    assert (np.diff(so_far, axis=1) >= 0).all()
    np.testing.assert_array_equal(so_far, np.maximum.accumulate(best, axis=1))
    # selection works: the mean climbs well above the random start
    assert (mean[:, -1] > mean[:, 0] + 5).all()
    np.testing.assert_array_equal(final.best_fitness, so_far[:, -1])
    # the recorded best chromosome has the recorded fitness
    prog = final.population._replace(genes=final.best_genes[:, None], weights=final.best_weights[:, None])
    refit = jax.vmap(lambda p: _onemax(p, None, None))(prog)[:, 0]
    np.testing.assert_array_equal(refit, final.best_fitness)
    np.testing.assert_array_equal(succeeded(ONEMAX, final.best_fitness), final.best_fitness >= SPEC.chromosome_len)


@pytest.fixture(scope="module")
def single():
    return _evaluated_init(evolve.run_key(7, 5))


def test_step_keeps_the_elite_unchanged(single):
    s = single
    i = int(jnp.argmax(s.fitness))
    s1, m = evolve.step(s, SPEC, ONEMAX, PARAMS, elitism=1)
    np.testing.assert_array_equal(s1.population.genes[0], s.population.genes[i])
    np.testing.assert_array_equal(s1.population.weights[0], s.population.weights[i])
    assert float(s1.fitness[0]) == float(s.fitness[i]) and float(m.best) >= float(s.fitness[i])
    assert int(s1.generation) == 1


def test_a_run_is_the_same_alone_and_in_a_batch(history, single):
    """Seeding: run r's key derives from (seed, r) alone."""
    _, m = history
    r = 5
    _, m_alone = evolve.run(single, SPEC, ONEMAX, PARAMS, GENS)
    np.testing.assert_array_equal(m_alone.best, m.best[r])
    np.testing.assert_array_equal(m_alone.best_genes, m.best_genes[r])
    keys = jax.random.key_data(evolve.run_keys(7, RUNS))
    np.testing.assert_array_equal(keys[r], jax.random.key_data(evolve.run_keys(7, [r]))[0])
    assert len({tuple(np.asarray(k).ravel()) for k in keys}) == RUNS


def test_run_equals_chained_steps(single):
    """``run`` is ``step`` in ``lax.scan``: chaining steps by hand (as a
    checkpoint-and-resume would) gives the same run."""
    final, m = evolve.run(single, SPEC, ONEMAX, PARAMS, GENS)
    s, best = single, []
    for _ in range(GENS):
        s, mg = evolve.step(s, SPEC, ONEMAX, PARAMS)
        best.append(float(mg.best))
    np.testing.assert_array_equal(s.population.genes, final.population.genes)
    np.testing.assert_array_equal(s.population.weights, final.population.weights)
    np.testing.assert_array_equal(s.fitness, final.fitness)
    np.testing.assert_array_equal(jax.random.key_data(s.key), jax.random.key_data(final.key))
    np.testing.assert_array_equal(best, m.best)


def test_generation_of_100_x_20_runs_compiles_once(states0):
    """One compiled call per generation of 20 runs x 100 individuals, and no
    retrace on the next generation (nor for other traced rates/selection)."""

    def step_runs(states, spec, task, params, elitism=1, lengths=DEFAULT_LENGTHS):
        return jax.vmap(lambda s: evolve._step(s, spec, task, params, elitism, lengths))(states)

    traced = jax.jit(chex.assert_max_traces(step_runs, n=1), static_argnames=("spec", "task", "elitism", "lengths"))
    s, _ = traced(states0, SPEC, ONEMAX, PARAMS)
    s, _ = traced(s, SPEC, ONEMAX, PARAMS)
    other = PARAMS._replace(rates=paper_rates(SPEC, mutation=0.2), selection=transform_id("rank"))
    s, m = traced(s, SPEC, ONEMAX, other)
    chex.assert_shape(m.best, (RUNS,))
    assert (np.asarray(s.generation) == 3).all()
    chex.clear_trace_counter()


def test_nan_fitness_is_the_worst():
    s = _evaluated_init(jax.random.key(0), ONEMAX_NAN)
    s, m = evolve.run(s, SPEC, ONEMAX_NAN, PARAMS, GENS)
    assert np.isfinite(np.asarray(s.best_fitness))
    assert np.isfinite(np.asarray(m.mean)).all() and np.isfinite(np.asarray(m.best)).all()
    assert (np.asarray(m.n_nonfinite) > 0).any()
    assert int(s.best_genes[0, 0]) != 0
    assert not np.isnan(float(s.fitness[0]))  # slot 0 holds the elite


def test_elitism_out_of_range_raises(single):
    with pytest.raises(ValueError, match="elitism"):
        evolve.step(single, SPEC, ONEMAX, PARAMS, elitism=POP + 1)


def _onemax_noisy(programs, key, task_params):
    """OneMax plus key-dependent noise, so the evaluation key is checked too."""
    return _onemax(programs, key, task_params) + jax.random.uniform(key, (programs.genes.shape[0],))


ONEMAX_NOISY = Task(fitness=_onemax_noisy, name="onemax_noisy", express=lambda spec, pop, ep: pop)


@pytest.mark.parametrize("task", [ONEMAX, ONEMAX_NOISY], ids=lambda t: t.name)
def test_init_then_step_equals_an_explicit_evaluation(task):
    """``init`` draws the population from ``k_pop`` of ``split(key, 3)`` and
    keeps ``key``; the first ``step`` evaluates that population as it is with
    ``k_fit`` and continues with ``k_next``: a run has one random stream."""
    key = evolve.run_key(3, 2)
    k_pop, k_fit, k_next = jax.random.split(key, 3)
    pop = random_population(k_pop, SPEC, POP)
    fitness = np.asarray(task.fitness(pop, k_fit, None), np.float32)
    raw = evolve.init(key, SPEC, POP)
    np.testing.assert_array_equal(raw.population.genes, pop.genes)
    np.testing.assert_array_equal(raw.population.weights, pop.weights)
    np.testing.assert_array_equal(jax.random.key_data(raw.key), jax.random.key_data(key))
    assert int(raw.generation) == -1
    lazy, m = evolve.step(raw, SPEC, task, PARAMS)
    np.testing.assert_array_equal(lazy.population.genes, pop.genes)
    np.testing.assert_array_equal(lazy.population.weights, pop.weights)
    np.testing.assert_array_equal(lazy.fitness, fitness)
    np.testing.assert_array_equal(jax.random.key_data(lazy.key), jax.random.key_data(k_next))
    i = int(np.argmax(fitness))
    np.testing.assert_array_equal(lazy.best_genes, pop.genes[i])
    np.testing.assert_array_equal(lazy.best_weights, pop.weights[i])
    assert float(lazy.best_fitness) == float(fitness[i])
    assert int(lazy.generation) == 0
    assert float(m.best) == float(fitness.max())
    assert float(m.mean) == pytest.approx(float(fitness.mean()), rel=1e-6)
