"""Random draws equal bit for bit to ``jax.random``'s, in code that XLA:CPU
compiles and runs faster, and the fusion fence they sit behind.

Under JAX's default Threefry key and partitionable scheme
(``jax_threefry_partitionable``), element ``i`` of a flattened draw of
shape ``s`` hashes the counter ``(0, i)`` with the key (Threefry-2x32,
Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", 2011) and
xors the two output words: :func:`bits`.  :func:`uniform`,
:func:`bernoulli` and :func:`randint` then follow ``jax.random``'s own
formulas on those bits.  Any other key type or setting calls
``jax.random`` itself, so results never depend on which path ran.

Why: XLA:CPU lowers ``jax.random``'s hash as a loop of 5 iterations over
the whole output, which writes and reads the arrays once per iteration and
compiles slowly (a run's initial population, bernoulli, randint and
uniform alike).  The unrolled hash fuses into one pass, and the result is
materialised once, which matters most for the small draws of the XOR
sweep's variation (``python -m benchmarks.xor_throughput``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

try:
    from jax.extend.core import jaxpr_as_fun as _jaxpr_as_fun
except ImportError:  # JAX releases before jax.extend.core held it
    from jax.core import jaxpr_as_fun as _jaxpr_as_fun

_THREEFRY_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def threefry2x32(k0, k1, x0, x1):
    """The Threefry-2x32 block cipher, 20 rounds, unrolled in plain uint32
    array code so that XLA fuses the whole hash into one vectorised loop."""
    k2 = k0 ^ k1 ^ jnp.uint32(0x1BD11BDA)
    ks = (k0, k1, k2)
    x0, x1 = x0 + k0, x1 + k1
    for i in range(5):
        for r in _THREEFRY_ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = (x1 << jnp.uint32(r)) | (x1 >> jnp.uint32(32 - r))
            x1 = x1 ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + jnp.uint32(i + 1)
    return x0, x1


def _typed(key) -> bool:
    return jnp.issubdtype(key.dtype, jax.dtypes.prng_key)


def _fast_ok(key, shape) -> bool:
    if not jax.config.jax_threefry_partitionable or math.prod(shape) >= 2**32:
        return False
    if _typed(key):
        return str(jax.random.key_impl(key)) in ("threefry2x32", "fry")
    return key.dtype == jnp.uint32 and key.shape == (2,) and jax.config.jax_default_prng_impl == "threefry2x32"


def _key_data(key):
    return jax.random.key_data(key) if _typed(key) else key


def _hash(data, n: int):
    """Both words of the hash of the counters ``(0, 0) .. (0, n-1)``."""
    count = jax.lax.iota(jnp.uint32, n)  # flat: one long vectorisable loop
    return threefry2x32(data[0], data[1], jnp.zeros_like(count), count)


def _hash_bits(data, n: int):
    a, b = _hash(data, n)
    return a ^ b


def _fenced(fn, data, fenced: bool):
    # Fenced: without it XLA may fuse the hash (about 100 integer ops an
    # element) into every consumer and recompute it for each element that
    # reads a draw.  Unfenced: draws read once each (an initial population)
    # compile faster (a fence under nested vmaps is traced at every level).
    return fence(fn, data, data[0]) if fenced else fn(data)


def bits(key, shape, fenced: bool = True) -> jax.Array:
    """``jax.random.bits(key, shape)`` (uint32), bit for bit.  ``key``: a
    typed key or a legacy ``uint32[2]`` key; ``shape``: a static tuple;
    ``fenced``: behind a :func:`fence` (for draws read many times)."""
    shape = tuple(int(d) for d in shape)
    if not _fast_ok(key, shape):
        return jax.random.bits(key, shape, jnp.uint32)
    return _fenced(lambda d: _hash_bits(d, math.prod(shape)), _key_data(key), fenced).reshape(shape)


def split(key, num: int = 2) -> jax.Array:
    """``jax.random.split(key, num)``, bit for bit: key ``i`` is both words
    of the hash of the counter ``(0, i)``.  Typed keys give typed keys.
    Not fenced: a few keys, each read whole by the next draw."""
    if not _fast_ok(key, (num,)):
        return jax.random.split(key, num)
    out = jnp.stack(_hash(_key_data(key), num), axis=-1)
    return jax.random.wrap_key_data(out, impl=jax.random.key_impl(key)) if _typed(key) else out


def fold_in(key, i: int) -> jax.Array:
    """``jax.random.fold_in(key, i)`` for a static int ``i`` (it hashes the
    counter ``(0, i)``: key ``i`` of a split), bit for bit."""
    if not _fast_ok(key, ()) or not 0 <= i < 2**32:
        return jax.random.fold_in(key, i)
    d = _key_data(key)
    out = jnp.stack(threefry2x32(d[0], d[1], jnp.uint32(0), jnp.uint32(i)))
    return jax.random.wrap_key_data(out, impl=jax.random.key_impl(key)) if _typed(key) else out


def uniform(key, shape, minval: float = 0.0, maxval: float = 1.0, fenced: bool = True) -> jax.Array:
    """``jax.random.uniform(key, shape, float32, minval, maxval)``, bit for
    bit (``minval``/``maxval`` static floats)."""
    shape = tuple(int(d) for d in shape)
    if not _fast_ok(key, shape):
        return jax.random.uniform(key, shape, jnp.float32, minval, maxval)
    data = _key_data(key)

    def draw(d):
        mantissa = (_hash_bits(d, math.prod(shape)) >> jnp.uint32(9)) | jnp.uint32(0x3F800000)
        floats = jax.lax.bitcast_convert_type(mantissa, jnp.float32) - jnp.float32(1.0)
        if (minval, maxval) == (0.0, 1.0):
            return floats
        lo, hi = jnp.float32(minval), jnp.float32(maxval)
        return jnp.maximum(lo, floats * (hi - lo) + lo)  # jax.random's formula

    return _fenced(draw, data, fenced).reshape(shape)


def bernoulli(key, p: float, shape, fenced: bool = True) -> jax.Array:
    """``jax.random.bernoulli(key, p, shape)`` for a static float ``p``
    (float32 uniforms below ``p``), bit for bit."""
    return uniform(key, shape, fenced=fenced) < jnp.float32(p)


def randint(key, shape, minval: int, maxval: int, fenced: bool = True) -> jax.Array:
    """``jax.random.randint(key, shape, minval, maxval)`` (int32, static
    bounds), bit for bit: two words of bits from the key's two halves,
    reduced modulo the span as ``jax.random`` does (its bias included)."""
    shape = tuple(int(d) for d in shape)
    if not _fast_ok(key, shape) or not (-(2**31) <= minval and maxval <= 2**31 - 1):
        return jax.random.randint(key, shape, minval, maxval, jnp.int32)
    keys = split(key)  # jax.random.randint's two halves
    k1, k2 = keys[0], keys[1]
    span = max(maxval - minval, 0) or 1  # maxval <= minval: always minval
    multiplier = (2**16 % span) ** 2 % 2**32 % span  # in uint32, as jax.random computes it (wrapping)
    higher, lower = bits(k1, shape, fenced), bits(k2, shape, fenced)
    span_u, mult_u = jnp.uint32(span), jnp.uint32(multiplier)
    offset = ((higher % span_u) * mult_u + lower % span_u) % span_u
    return jnp.int32(minval) + offset.astype(jnp.int32)


def fence(fn, x, tag):
    """``fn(x)`` behind a fusion boundary: computed in a branch of a
    ``lax.cond`` whose predicate (from the traced uint32 scalar ``tag``) is
    always true but opaque to XLA.  ``fn``'s input and result are then
    materialised, so XLA neither recomputes an expensive ``fn`` (a hash) in
    every consumer of its result, nor fuses a chain of operators, each
    reading its input at several positions, into one expression that
    re-evaluates the whole chain per element read.  (An
    ``optimization_barrier`` does not stop that fusion on XLA:CPU.)  Under
    ``vmap`` the branch is batched inside (``custom_vmap``), so the predicate
    stays one scalar: a batched predicate would turn the ``cond`` into a
    select of both branches.  Other backends get ``fn(x)`` as is (a GPU
    ``cond`` reads its predicate on the host).

    ``fn`` is traced once, into a jaxpr; the branch and every ``vmap``
    level replay that jaxpr's primitives instead of running ``fn``'s
    Python again (for the operators, a large part of a generation's trace
    time)."""
    if jax.default_backend() != "cpu":
        return fn(x)
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(x)
    return _fence_jaxpr(closed, out_shape, x, jnp.asarray(tag, jnp.uint32))


def _fence_jaxpr(closed, out_shape, x, tag):
    out_tree = jax.tree.structure(out_shape)
    replay = _jaxpr_as_fun(closed)

    def run(x):
        return jax.tree.unflatten(out_tree, replay(*jax.tree.leaves(x)))

    @jax.custom_batching.custom_vmap
    def fenced(x, tag):
        return jax.lax.cond(
            (tag | jnp.uint32(1)) != jnp.uint32(0),
            run,
            lambda _: jax.tree.map(lambda o: jnp.zeros(o.shape, o.dtype), out_shape),
            x,
        )

    @fenced.def_vmap
    def _batched(axis_size, in_batched, x, tag):
        x_batched, tag_batched = in_batched
        x = jax.tree.map(lambda a, b: a if b else jnp.broadcast_to(a, (axis_size,) + a.shape), x, x_batched)
        out = fence(jax.vmap(run), x, tag[0] if tag_batched else tag)  # the replay, traced batched
        return out, jax.tree.map(lambda _: True, out)

    return fenced(x, tag)
