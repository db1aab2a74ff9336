"""The loop evaluator of long heads (``gepjax.head_loop.LoopKernel``): the
switch on the head length, agreement with the float64 reference evaluator on
random genomes of every function set, and with the unrolled evaluator on the
same genomes."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import activations, head_loop, karva
from gepjax import program as ev
from gepjax.genome import Population
from tests.engine.test_program import SPECS, _random_genomes, _random_inputs, _random_params, _reference

LONG = ev.LOOP_HEAD + 1  # a head the loop evaluator takes


def _evaluator(spec, loop: bool):
    def f(pop, params, X):
        progs = jax.vmap(lambda ind, p: ev._decode(spec, ind, p, loop))(pop, params)
        return jax.vmap(lambda prog: jax.vmap(lambda x: ev.apply(spec, prog, x))(X))(progs)

    return jax.jit(f)


def test_the_head_length_picks_the_evaluator():
    spec = SPECS["iflte"]
    short = ev.decode_population(spec, _random_genomes(np.random.default_rng(0), spec, 3), activations.eval_params())
    assert isinstance(short.kernel, ev.Kernel) and not ev.uses_loop(spec)
    long_spec = dataclasses.replace(spec, head=LONG)
    long_pop = _random_genomes(np.random.default_rng(0), long_spec, 3)
    long = ev.decode_population(long_spec, long_pop, activations.eval_params())
    assert isinstance(long.kernel, ev.LoopKernel) and ev.uses_loop(long_spec)
    assert all(leaf.shape[0] == 3 for leaf in jax.tree_util.tree_leaves(long.kernel))
    # The boundary: heads up to 8 are unrolled (their compile stays short),
    # the loop starts at 9.
    assert not ev.uses_loop(dataclasses.replace(spec, head=8))
    assert ev.uses_loop(dataclasses.replace(spec, head=ev.LOOP_HEAD)) and ev.LOOP_HEAD == 9


@pytest.mark.parametrize("name", list(SPECS))
def test_loop_evaluator_agrees_with_reference(name):
    _check_against_reference(dataclasses.replace(SPECS[name], head=LONG), n=150)


@pytest.mark.parametrize("name", ["neural-deepest-dt", "iflte"])
def test_loop_blocks_carry_every_push(name, monkeypatch):
    """Blocks of 3 (neurons) and 4 (other sets) positions over a head of 11:
    pushes cross from every block into the next ones, and the last block is
    a short one (a head not divisible by the block)."""
    monkeypatch.setattr(head_loop, "LOOP_BLOCK", (3, 4))
    spec = dataclasses.replace(SPECS[name], head=11)  # a spec no other test traces (apply caches per spec)
    one = jax.tree_util.tree_map(lambda a: a[0], _random_genomes(np.random.default_rng(0), spec, 1))
    prog = ev.decode(spec, one, activations.eval_params())
    jaxpr = str(jax.make_jaxpr(lambda p, x: ev.apply(spec, p, x))(prog, jnp.zeros(spec.n_terminals)))
    # the traced evaluator is the blocked one (not a cached default trace)
    loops = jaxpr.count(" while[") + jaxpr.count(" scan[")  # fori_loop with static bounds is a scan
    assert loops == (4 if name.startswith("neural") else 3)
    _check_against_reference(spec, n=60)


def _check_against_reference(spec, n: int):
    rng = np.random.default_rng(7)
    pop = _random_genomes(rng, spec, n)
    params = _random_params(rng, spec, n)
    X = _random_inputs(rng, spec)
    got = np.asarray(_evaluator(spec, True)(pop, params, jnp.asarray(X)))
    assert got.shape == (n, X.shape[0], spec.n_outputs) and not np.isnan(got).any()
    genes, warr = np.asarray(pop.genes), np.asarray(pop.weights).astype(np.float64)
    params_np = jax.tree_util.tree_map(np.asarray, params)
    checked = skipped = 0
    bad = []
    for p in range(n):
        pp = jax.tree_util.tree_map(lambda a: a[p], params_np)  # noqa: B023
        for b in range(X.shape[0]):
            for o, (val, err, amb) in enumerate(_reference(spec, genes[p], warr[p], X[b], pp)):
                if amb:
                    skipped += 1
                    continue
                checked += 1
                g = float(got[p, b, o])
                if not abs(g - val) <= 4 * err + 1e-5 * abs(val) + 1e-6:
                    bad.append((p, b, o, g, val, err, karva.to_karva(spec, genes[p])))
    assert not bad, f"{len(bad)} mismatches of {checked}, first {bad[:3]}"
    assert skipped <= 0.05 * (checked + skipped)


@pytest.mark.parametrize("name", ["neural-deepest-dt", "mixed-breadth", "iflte", "arithmetic_sqrt"])
def test_loop_and_unrolled_evaluators_agree(name):
    spec = SPECS[name]
    rng = np.random.default_rng(3)
    pop = _random_genomes(rng, spec, 400)
    params = _random_params(rng, spec, 400)
    X = jnp.asarray(_random_inputs(rng, spec))
    loop = np.asarray(_evaluator(spec, True)(pop, params, X))
    unrolled = np.asarray(_evaluator(spec, False)(pop, params, X))
    np.testing.assert_allclose(loop, unrolled, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name", ["xor-deepest", "iflte"])
def test_loop_terminal_root_outputs_its_terminal(name):
    spec = dataclasses.replace(SPECS[name], head=LONG)
    rng = np.random.default_rng(0)
    pop = _random_genomes(rng, spec, 20)
    genes = np.array(pop.genes)
    genes[:, :, 0] = spec.n_functions + np.arange(20)[:, None] % spec.n_terminals
    X = _random_inputs(rng, spec)
    got = np.asarray(
        _evaluator(spec, True)(
            Population(jnp.asarray(genes), pop.weights), _random_params(rng, spec, 20), jnp.asarray(X)
        )
    )
    want = X[:, np.arange(20) % spec.n_terminals].T[..., None]
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), rtol=1e-6)


def test_a_very_long_head_warns_before_compiling():
    from gepjax.genome import GenomeSpec, function_set

    spec = GenomeSpec(head=ev.WARN_HEAD + 1, n_genes=1, functions=function_set("iflte"), terminals=("a", "b"))
    pop = jax.eval_shape(lambda: _random_genomes(np.random.default_rng(0), spec, 2))
    with pytest.warns(UserWarning, match=f"head {ev.WARN_HEAD + 1}"):
        jax.eval_shape(lambda p: ev.decode_population(spec, p, activations.eval_params()), pop)


@pytest.mark.parametrize("name", ["neural-deepest-dt", "iflte"])
def test_programs_minor_loop_equals_a_plain_vmap_bit_for_bit(name, monkeypatch):
    """Under ``vmap`` over programs the loop evaluator runs with the programs
    on the minor axis (``head_loop._minor_loop``, from ``MINOR_HEAD``); its
    outputs equal a plain ``vmap`` of the one-program loop bit for bit:
    programs innermost under another vmap (rooms outside, as the simulator
    nests them), programs alone with one shared input, and one program over
    many inputs (the plain path)."""
    spec = dataclasses.replace(SPECS[name], head=max(head_loop.MINOR_HEAD) + 2)  # a head no other test traces
    rng = np.random.default_rng(5)
    n = 37
    progs = jax.vmap(lambda ind, p: ev._decode(spec, ind, p, True))(
        _random_genomes(rng, spec, n), _random_params(rng, spec, n)
    )
    X = jnp.asarray(rng.uniform(-3, 3, (3, n, spec.n_terminals)), jnp.float32)
    one = ev.apply.__wrapped__  # traced afresh under each setting (apply's own jit caches per spec)

    def outputs():
        nested = jax.jit(lambda ps, X: jax.vmap(lambda xr: jax.vmap(lambda p, x: one(spec, p, x))(ps, xr))(X))
        shared = jax.jit(lambda ps, x: jax.vmap(lambda p: one(spec, p, x))(ps))
        inputs = jax.jit(lambda ps, X: jax.vmap(lambda x: one(spec, jax.tree.map(lambda a: a[0], ps), x))(X[0]))
        return [np.asarray(f(progs, a)) for f, a in ((nested, X), (shared, X[0, 0]), (inputs, X))]

    minor = outputs()
    jaxpr = str(jax.make_jaxpr(lambda ps, x: jax.vmap(lambda p: one(spec, p, x))(ps))(progs, X[0, 0]))
    monkeypatch.setattr(head_loop, "MINOR_HEAD", (10**9, 10**9))
    plain = outputs()
    # the minor path traced its carries as (positions, programs), the plain one as (programs, positions)
    width = 1 if name.startswith("neural") else spec.max_arity
    assert f"f32[{spec.head * width},{n}]" in jaxpr
    assert [a.shape for a in minor] == [(3, n, 2), (n, 2), (n, 2)]
    for a, b in zip(minor, plain):
        assert not np.isnan(a).any() and a.tobytes() == b.tobytes()
