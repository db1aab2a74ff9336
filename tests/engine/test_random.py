"""gepjax._random against jax.random, bit for bit: every draw the engine
makes through it (splits, fold-ins, bits, uniforms, Bernoullis, randints)
over batched typed keys and a raw key, fenced and not.  All the draws of a
test are one compiled program and their references another (compile time)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gepjax import _random, evolve

KEYS = evolve.run_keys(3, 16)  # typed keys, batched as the engine batches runs
SHAPES = [(1,), (3, 5), (30, 2, 9)]
# Spans above 2**16 take jax.random's wrapping uint32 multiplier; empty and
# reversed ranges return the lower bound.
BOUNDS = [(8, 17), (5, 5), (6, 2), (-3, 70_000), (0, 2**31 - 1)]


def _draws(r, k):
    """Every case, drawn with ``r`` (gepjax._random or a jax.random shim)."""
    out = {}
    for shape in SHAPES:
        for fenced in (True, False):
            out[f"bits{shape}{fenced}"] = r.bits(k, shape, fenced)
            for lo, hi in [(0.0, 1.0), (-1.0, 1.0), (0.3, 0.7)]:
                out[f"uniform{shape}{lo},{hi}{fenced}"] = r.uniform(k, shape, lo, hi, fenced)
            out[f"bernoulli{shape}{fenced}"] = r.bernoulli(k, 0.5, shape, fenced)
    for lo, hi in BOUNDS:
        out[f"randint{lo},{hi}"] = r.randint(k, (30, 2, 9), lo, hi)
    for n in (1, 2, 5, 100):
        out[f"split{n}"] = jax.random.key_data(r.split(k, n))
        out[f"fold_in{n}"] = jax.random.key_data(r.fold_in(k, n))
    return out


class _Reference:
    bits = staticmethod(lambda k, shape, fenced: jax.random.bits(k, shape, jnp.uint32))
    uniform = staticmethod(lambda k, shape, lo, hi, fenced: jax.random.uniform(k, shape, jnp.float32, lo, hi))
    bernoulli = staticmethod(lambda k, p, shape, fenced: jax.random.bernoulli(k, p, shape))
    randint = staticmethod(lambda k, shape, lo, hi: jax.random.randint(k, shape, lo, hi))
    split = staticmethod(jax.random.split)
    fold_in = staticmethod(jax.random.fold_in)


def test_every_draw_equals_jax_random():
    ours = jax.jit(jax.vmap(lambda k: _draws(_random, k)))(KEYS)
    ref = jax.jit(jax.vmap(lambda k: _draws(_Reference, k)))(KEYS)
    assert ours.keys() == ref.keys()
    for name in ours:
        np.testing.assert_array_equal(ours[name], ref[name], err_msg=name)
        assert ours[name].dtype == ref[name].dtype, name
    raw = jax.random.key_data(KEYS[0])  # legacy uint32[2] keys stay raw
    np.testing.assert_array_equal(_random.split(raw, 5), jax.random.split(raw, 5))
    assert jax.random.key_impl(_random.split(KEYS[0], 3)) == jax.random.key_impl(KEYS[0])


def test_initial_population_equals_jax_random():
    # The reference: genome.random_individual written with jax.random itself.
    from gepjax.experiments.sweep import resolve
    from gepjax.genome import random_individual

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

    ours = jax.jit(jax.vmap(lambda k: tuple(random_individual(k, spec))))(KEYS)
    ref = jax.jit(jax.vmap(reference))(KEYS)
    np.testing.assert_array_equal(ours[0], ref[0])
    np.testing.assert_array_equal(ours[1], ref[1])
