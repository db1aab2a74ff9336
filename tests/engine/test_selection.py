"""Roulette selection, its fitness-to-weight transforms, and elitism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gepjax import selection as sel
from gepjax.genome import SpecError

P = 64
N_DRAWS = 20_000

nan, inf = float("nan"), float("inf")


@pytest.fixture(scope="module")
def roulette():
    return jax.jit(sel.roulette, static_argnames="n")


@pytest.fixture(scope="module")
def weights():
    return jax.jit(sel.roulette_weights)


def test_transform_names():
    assert sel.TRANSFORMS == ("clamp_zero", "shift_min", "rank")
    assert int(sel.transform_id("rank")) == 2
    with pytest.raises(SpecError, match="selection"):
        sel.transform_id("tournament")


def test_transforms_values(weights):
    f = jnp.array([-1.0, 2.0, nan, 4.0, 2.0, -inf])
    np.testing.assert_allclose(weights(f, 0), [0, 2, 0, 4, 2, 0])
    np.testing.assert_allclose(weights(f, 1), [0, 3, 0, 5, 3, 0])
    # rank among finite values, ties share their average rank, non-finite 0
    np.testing.assert_allclose(weights(f, 2), [1, 2.5, 0, 4, 2.5, 0])


def test_all_zero_weights_select_uniformly_over_finite(weights):
    f = jnp.array([-5.0, -1.0, nan, 0.0])
    np.testing.assert_allclose(weights(f, 0), [1, 1, 0, 1])
    np.testing.assert_allclose(weights(jnp.full(4, nan), 0), [1, 1, 1, 1])
    np.testing.assert_allclose(weights(jnp.full(4, 3.0), 1), [1, 1, 1, 1])  # shift_min of a flat generation


def test_shift_min_is_flattened_by_a_wanderer(weights):
    """docs/design.md: one wanderer at -20000 makes shift_min nearly
    uniform, which is why clamp_zero is the default."""
    f = jnp.array([-20000.0, 10.0, 50.0, 70.0])
    w = np.asarray(weights(f, 1))
    p = w[1:] / w[1:].sum()
    assert p.max() / p.min() < 1.01
    w0 = np.asarray(weights(f, 0))
    assert w0[3] / w0[1] == pytest.approx(7.0)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    fit=st.lists(st.one_of(st.floats(-100, 100), st.just(nan), st.just(-inf)), min_size=P, max_size=P),
    transform=st.integers(0, 2),
    seed=st.integers(0, 2**31 - 1),
)
def test_roulette_never_picks_weight_zero_when_others_have_weight(roulette, weights, fit, transform, seed):
    f = jnp.asarray(fit, jnp.float32)
    w = np.asarray(weights(f, transform))
    idx = np.asarray(roulette(jax.random.key(seed), f, n=N_DRAWS, transform=transform))
    assert idx.shape == (N_DRAWS,) and idx.dtype == np.int32
    assert ((idx >= 0) & (idx < P)).all()
    assert (w[idx] > 0).all(), "an individual of weight 0 was selected"
    assert (np.isfinite(np.asarray(f))[idx]).all() or not np.isfinite(np.asarray(f)).any()


def test_roulette_frequencies_follow_weights(roulette):
    f = jnp.zeros(P).at[:4].set(jnp.array([1.0, 2.0, 3.0, 4.0]))
    idx = np.asarray(roulette(jax.random.key(0), f, n=N_DRAWS, transform=0))
    counts = np.bincount(idx, minlength=P)
    assert counts[4:].sum() == 0
    np.testing.assert_allclose(counts[:4] / N_DRAWS, [0.1, 0.2, 0.3, 0.4], atol=0.015)


def test_transform_is_traced_one_compile(roulette):
    f = jnp.arange(P, dtype=jnp.float32)
    roulette(jax.random.key(0), f, n=N_DRAWS, transform=jnp.int32(0))
    before = roulette._cache_size()
    for t in range(1, 3):
        roulette(jax.random.key(t), f, n=N_DRAWS, transform=jnp.int32(t))
    assert roulette._cache_size() == before


def test_elite_indices():
    f = jnp.array([3.0, nan, 7.0, 7.0, -1.0, inf])
    np.testing.assert_array_equal(sel.elite_indices(f, 1), [2])
    np.testing.assert_array_equal(sel.elite_indices(f, 3), [2, 3, 0])
    assert int(sel.elite_indices(jnp.array([nan, nan, 1.0]), 1)[0]) == 2
