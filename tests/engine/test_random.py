"""gepjax._random against jax.random, bit for bit: every draw the engine
makes through it (splits, fold-ins, bits, uniforms, Bernoullis, randints)
over batched typed keys and a raw key, fenced and not."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import _random, evolve

KEYS = evolve.run_keys(3, 16)  # typed keys, batched as the engine batches runs
RAW = jax.random.key_data(KEYS[0])
SHAPES = [(1,), (3, 5), (30, 2, 9)]


def _same(fast, ref):
    a = jax.jit(jax.vmap(fast))(KEYS)
    b = jax.jit(jax.vmap(ref))(KEYS)
    np.testing.assert_array_equal(a, b)
    assert a.dtype == b.dtype


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("fenced", [True, False])
def test_bits_uniform_bernoulli(shape, fenced):
    _same(lambda k: _random.bits(k, shape, fenced), lambda k: jax.random.bits(k, shape, jnp.uint32))
    for lo, hi in [(0.0, 1.0), (-1.0, 1.0), (0.3, 0.7)]:
        _same(lambda k: _random.uniform(k, shape, lo, hi, fenced),
              lambda k: jax.random.uniform(k, shape, jnp.float32, lo, hi))
    _same(lambda k: _random.bernoulli(k, 0.5, shape, fenced), lambda k: jax.random.bernoulli(k, 0.5, shape))


@pytest.mark.parametrize("bounds", [(8, 17), (5, 5), (6, 2), (-3, 70_000), (0, 2**31 - 1)])
def test_randint_including_its_bias_and_wrapping(bounds):
    # Spans above 2**16 take jax.random's wrapping uint32 multiplier.
    lo, hi = bounds
    _same(lambda k: _random.randint(k, (30, 2, 9), lo, hi), lambda k: jax.random.randint(k, (30, 2, 9), lo, hi))


@pytest.mark.parametrize("n", [1, 2, 5, 100])
def test_split_and_fold_in(n):
    _same(lambda k: jax.random.key_data(_random.split(k, n)), lambda k: jax.random.key_data(jax.random.split(k, n)))
    np.testing.assert_array_equal(_random.split(RAW, n), jax.random.split(RAW, n))  # raw uint32[2] keys stay raw
    _same(lambda k: jax.random.key_data(_random.fold_in(k, n)), lambda k: jax.random.key_data(jax.random.fold_in(k, n)))
    assert jax.random.key_impl(_random.split(KEYS[0], n)) == jax.random.key_impl(KEYS[0])


def test_initial_population_equals_jax_random():
    # genome.random_individual written with jax.random itself, as it was.
    from gepjax.experiments.sweep import resolve

    spec = resolve("configs/gepnn-ramp.toml", []).spec()

    def reference(key):
        k_kind, k_fun, k_term, k_dom, k_w = jax.random.split(key, 5)
        G, h = spec.n_genes, spec.head
        is_fun = jax.random.bernoulli(k_kind, 0.5, (G, h))
        fun = jax.random.randint(k_fun, (G, h), 0, spec.n_functions)
        term = jax.random.randint(k_term, (G, spec.expr_len), spec.n_functions, spec.n_symbols)
        dom = jax.random.randint(k_dom, (G, spec.dw_len + spec.dt_len), 0, spec.array_size)
        genes = jnp.concatenate([jnp.where(is_fun, fun, term[:, :h]), term[:, h:], dom], axis=1)
        w = jax.random.uniform(k_w, (G, spec.array_size), jnp.float32, *spec.weight_range)
        return genes, w

    from gepjax.genome import random_individual

    ours = jax.jit(jax.vmap(lambda k: tuple(random_individual(k, spec))))(KEYS)
    ref = jax.jit(jax.vmap(reference))(KEYS)
    np.testing.assert_array_equal(ours[0], ref[0])
    np.testing.assert_array_equal(ours[1], ref[1])
