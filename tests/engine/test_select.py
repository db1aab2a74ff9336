"""``gepjax._select.take``: every read path (chain of selects, one-hot sum,
gather) equals NumPy's indexing bit for bit, under ``vmap`` too."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gepjax import _select

# Lengths on both sides of each switch: the chain up to CHAIN_MAX, the
# one-hot sum up to one_hot_max (here 24), the gather beyond.
LENGTHS = (1, 2, 7, _select.CHAIN_MAX, _select.CHAIN_MAX + 1, 24, 25, 40)


def _values(n, dtype, rng):
    if dtype == np.float32:
        x = rng.normal(size=n).astype(np.float32)
        special = np.array([-0.0, np.nan, np.inf, -np.inf, 1e-45], np.float32)
        x[: min(n, 5)] = special[: min(n, 5)]
        return x
    return rng.integers(-(2**31), 2**31 - 1, size=n, dtype=np.int64).astype(dtype)


@pytest.mark.parametrize("n", LENGTHS)
@pytest.mark.parametrize("dtype", [np.int32, np.float32, np.bool_])
def test_take_equals_numpy_indexing_bit_for_bit(n, dtype):
    rng = np.random.default_rng(n)
    x = rng.integers(0, 2, size=n).astype(bool) if dtype == np.bool_ else _values(n, dtype, rng)
    idx = rng.integers(0, n, size=(3, 11)).astype(np.int32)
    got = np.asarray(_select.take(jnp.asarray(x), jnp.asarray(idx), 24))
    assert got.dtype == x.dtype and got.shape == idx.shape
    assert got.tobytes() == x[idx].tobytes()


@pytest.mark.parametrize("n", (5, _select.CHAIN_MAX + 3))
def test_take_under_vmap_reads_each_rows_own_array(n):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(6, n)).astype(np.float32)
    idx = rng.integers(0, n, size=(6, 4)).astype(np.int32)
    got = jax.vmap(lambda a, i: _select.take(a, i, 64))(jnp.asarray(x), jnp.asarray(idx))
    assert np.asarray(got).tobytes() == np.take_along_axis(x, idx, axis=1).tobytes()
