"""Evolution works end to end: GEP-NN with step units solves XOR,
the 6-multiplexer is solved in most seeds of a small run (slow), and
symbolic regression with arithmetic functions recovers a polynomial.

Each problem compiles once (``evolve_setup`` with its spec and task); the
runs of a test are one vmapped call."""

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import evolve, karva, program
from gepjax.activations import eval_params
from gepjax.genome import GenomeSpec, Population, function_set
from gepjax.problems import boolean as tasks
from gepjax.problems import regression
from gepjax.task import succeeded


def _max_fitness(setup):
    """The instance's maximum: a Boolean task's number of cases (its Task has
    none); regression succeeds by its ``success_level`` instead."""
    data = setup.params.task
    return float(data.y.shape[0]) if isinstance(data, tasks.BooleanData) else None


def _solve(setup, seed, n_runs, n_generations=None):
    t = time.perf_counter()
    states, m = tasks.evolve_setup(setup, seed=seed, n_runs=n_runs, n_generations=n_generations)
    G = setup.n_generations if n_generations is None else n_generations
    assert m.best_so_far.shape == (n_runs, G + 1)  # generation 0 (the initial population) .. G
    ok = np.asarray(succeeded(setup.task, m.best_so_far[:, -1], _max_fitness(setup)))
    return states, m, ok, time.perf_counter() - t


def _first_success(setup, m):
    """The first generation (0 = the initial population) at which each run succeeded, -1 if none."""
    hits = np.asarray(succeeded(setup.task, m.best_so_far, _max_fitness(setup)))
    return [int(np.argmax(h)) if h.any() else -1 for h in hits]


# --- truth tables and hand-built solutions -------------------------------------


def test_truth_tables():
    x = tasks.xor_data()
    np.testing.assert_array_equal(x.y, [0, 1, 1, 0])
    m = tasks.multiplexer6_data()
    assert m.X.shape == (64, 6) and float(m.y.sum()) == 32
    # lexicographic order of (a0 a1 d0 d1 d2 d3): case 0b100100 has address 2 -> d2 = 1
    assert float(m.y[0b100010]) == 1 and float(m.y[0b100100]) == 0 and float(m.y[0b010100]) == 1


def test_ferreira_xor_network_scores_four():
    """docs/design.md: ``DDDabab`` with Dw ``752393`` and Ferreira's
    weight array computes XOR with step units (threshold 1)."""
    spec = GenomeSpec(
        head=3,
        n_genes=1,
        functions=function_set("xor"),
        terminals=("a", "b"),
        neural=True,
        weight_array_size=10,
        combine="single",
    )
    genes = karva.parse_chromosome(spec, ["DDDabab752393"])
    w = jnp.array([[-1.978, 0.514, -0.465, 1.22, -1.686, -1.797, 0.197, 1.606, 0, 1.753]], jnp.float32)
    pop = Population(jnp.asarray(genes)[None], w[None])
    task = tasks.boolean_task(spec, "first", "xor")
    params = evolve.EvolveParams(eval_params("step"), None, None, tasks.xor_data())
    assert float(evolve.evaluate_fitness(spec, task, pop, params, jax.random.key(0))[0]) == 4.0


def test_multiplexer_hand_solution_scores_64():
    """Four T neurons, one minterm per gene, ORed: address 00 -> c (weights
    -2, -2, 1.5), 01 -> d and 10 -> e (-2, 0.5, 0.5), 11 -> f (0.4 x 3);
    the two spare genes are silent U neurons (weight -2)."""
    p = tasks.multiplexer6()
    spec = p.spec
    tail = "a" * spec.tail
    genes = karva.parse_chromosome(
        spec,
        [
            "Tabca" + tail + "002" + "0" * 12,
            "Tabda" + tail + "011" + "0" * 12,
            "Tbaea" + tail + "011" + "0" * 12,
            "Tabfa" + tail + "333" + "0" * 12,
            "Uaaaa" + tail + "0" * 15,
            "Ubbbb" + tail + "0" * 15,
        ],
    )
    assert spec.n_genes == 6
    w = jnp.array([-2, 0.5, 1.5, 0.4] + [0] * 6, jnp.float32)
    pop = Population(jnp.asarray(genes)[None], jnp.tile(w, (1, 6, 1)))
    assert float(evolve.evaluate_fitness(spec, p.task, pop, p.params, jax.random.key(0))[0]) == 64.0
    one_wrong = Population(pop.genes.at[0, 3, 3].set(spec.symbols.index("e")), pop.weights)
    assert float(evolve.evaluate_fitness(spec, p.task, one_wrong, p.params, jax.random.key(0))[0]) < 64.0


# --- XOR -------------------------------------------------------------------------------

XOR = tasks.xor()  # Ferreira's redundant system: 30 individuals, 50 generations
XOR_RUNS = 20


@pytest.fixture(scope="module")
def xor_result():
    return _solve(XOR, seed=0, n_runs=XOR_RUNS)


def test_xor_solved_end_to_end(xor_result):
    states, m, ok, secs = xor_result
    print(
        f"XOR: {ok.sum()}/{XOR_RUNS} runs solved in 50 generations of 30 (first at {_first_success(XOR, m)}), {secs:.1f}s incl. compile"  # noqa: E501
    )
    assert ok.sum() >= XOR_RUNS // 2  # Ferreira reports 77% with this setting; we measure about 2/3
    r = int(np.argmax(ok))
    best = Population(states.best_genes[r], states.best_weights[r])
    prog = program.decode(XOR.spec, best, XOR.params.eval)
    out = jax.vmap(lambda x: program.apply(XOR.spec, prog, x))(XOR.params.task.X)[:, 0]
    np.testing.assert_array_equal(out, [0, 1, 1, 0])
    # the printed Karva string evaluates to XOR with the literature entry point too
    gene = karva.to_karva(XOR.spec, best)[0]
    weights = [float(v) for v in np.asarray(best.weights[0])]
    arity = {"D": 2, "T": 3, "Q": 4}
    for (a, b), want in zip([(0, 0), (0, 1), (1, 0), (1, 1)], [0, 1, 1, 0]):
        assert (
            karva.evaluate(gene, head=4, arity=arity, inputs={"a": a, "b": b}, weights=weights, activation="step")
            == want
        )


def test_xor_runs_do_not_recompile(xor_result):
    n = tasks._evolve_runs._cache_size()  # the jitted vmap(init) + vmap(run) behind evolve_setup
    assert n >= 1
    _solve(XOR, seed=1, n_runs=XOR_RUNS)
    assert tasks._evolve_runs._cache_size() == n


@pytest.mark.slow
def test_xor_success_rate_over_100_runs():
    _, m, ok, secs = _solve(XOR, seed=1, n_runs=100)
    print(f"XOR: {ok.mean():.0%} of 100 runs, {secs:.1f}s")
    assert ok.mean() >= 0.6


# --- symbolic regression -------------------------------------------------------------

SYMREG = regression.symbolic_regression()  # x^4 + x^3 + x^2 + x, 3 genes of head 6, 50 x 100


def test_symbolic_regression_recovers_the_polynomial():
    states, m, ok, secs = _solve(SYMREG, seed=0, n_runs=10)
    mse = np.asarray(regression.mse_of(m.best_so_far[:, -1]))
    print(
        f"symreg: {ok.sum()}/10 runs with MSE < 1e-4 (first at {_first_success(SYMREG, m)}), {secs:.1f}s incl. compile"
    )
    assert ok.sum() >= 9 and (mse[ok] < 1e-4).all()
    # a recovered program is the polynomial itself: it generalises outside the samples
    r = int(np.argmax(ok))
    prog = program.decode(SYMREG.spec, Population(states.best_genes[r], states.best_weights[r]), SYMREG.params.eval)
    x = jnp.linspace(-3.0, 3.0, 13)
    got = jax.vmap(lambda v: program.apply(SYMREG.spec, prog, v[None]))(x)[:, 0]
    np.testing.assert_allclose(got, x**4 + x**3 + x**2 + x, rtol=1e-4, atol=1e-4)


# --- 6-multiplexer -----------------------------------------------------------------------


@pytest.mark.slow
def test_multiplexer6_solved_in_most_seeds():
    """The "modular" setting (tasks.multiplexer6): 10 seeds x 200
    individuals x 500 generations; Ferreira's own setting solves 6%."""
    problem = tasks.multiplexer6()
    _, m, ok, secs = _solve(problem, seed=0, n_runs=10)
    print(f"6-mux: {ok.sum()}/10 runs (first at {_first_success(problem, m)}), {secs:.1f}s incl. compile")
    assert ok.sum() >= 7
