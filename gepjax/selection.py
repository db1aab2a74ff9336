"""Roulette-wheel selection and elitism (paper section IV-B-7: "generational
and used replication to pass the best organism in the previous generation.
Roulette wheel selection was used to select parent organisms").

Fitness becomes a roulette weight through a transform picked by a traced
int id (``TRANSFORMS[id]``), so the transform can be a sweep axis:

- ``clamp_zero`` (default, Ferreira's practice): negative fitness gets
  weight 0.
- ``shift_min``: ``f - min f``; one wanderer at -20000 makes it nearly
  uniform (docs/design.md), hence not the default.
- ``rank``: linear ranking, weight = rank (1 for the worst finite fitness),
  ties share their average rank.

Non-finite fitness (NaN, and +-inf, which no task should produce) counts
as the worst: weight 0 under every transform.  When every weight is 0
(e.g. a generation of negative fitnesses under ``clamp_zero``) selection is
uniform over the finite individuals, or over all when none is finite.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gepjax._random import uniform
from gepjax.genome import SpecError

TRANSFORMS = ("clamp_zero", "shift_min", "rank")
TRANSFORM_ID = {name: i for i, name in enumerate(TRANSFORMS)}


def transform_id(name: str) -> jax.Array:
    """The traced id of a transform name (raises :class:`SpecError` naming
    the field for an unknown name)."""
    if name not in TRANSFORM_ID:
        raise SpecError("selection", f"must be one of {TRANSFORMS}, got {name!r}")
    return jnp.asarray(TRANSFORM_ID[name], jnp.int32)


def sanitize(fitness: jax.Array) -> jax.Array:
    """Fitness with non-finite values replaced by ``-inf`` (the worst), for
    argmax/top-k and statistics."""
    return jnp.where(jnp.isfinite(fitness), fitness, -jnp.inf)


def clamp_zero(fitness: jax.Array) -> jax.Array:
    """``max(f, 0)``; non-finite -> 0."""
    return jnp.where(jnp.isfinite(fitness) & (fitness > 0), fitness, 0.0)


def shift_min(fitness: jax.Array) -> jax.Array:
    """``f - min(finite f)``; non-finite -> 0 (so the worst gets 0 too)."""
    fin = jnp.isfinite(fitness)
    low = jnp.min(jnp.where(fin, fitness, jnp.inf))
    return jnp.where(fin, fitness - low, 0.0)


def rank(fitness: jax.Array) -> jax.Array:
    """Average rank among the finite values (1 = worst); non-finite -> 0.
    Pairwise comparison, O(P^2): cheap for populations of a few hundred,
    and fair to ties (a plain argsort would favour the later index)."""
    fin = jnp.isfinite(fitness)
    f = jnp.where(fin, fitness, 0.0)
    other = fin[None, :]
    below = jnp.sum((f[None, :] < f[:, None]) & other, axis=1)
    equal = jnp.sum((f[None, :] == f[:, None]) & other, axis=1)  # includes self
    return jnp.where(fin, below + (equal + 1) / 2.0, 0.0).astype(jnp.float32)


_TRANSFORM_FNS = (clamp_zero, shift_min, rank)
assert len(_TRANSFORM_FNS) == len(TRANSFORMS)


def roulette_weights(fitness: jax.Array, transform) -> jax.Array:
    """``(P,)`` non-negative roulette weights (not normalised) for the
    transform with traced id ``transform``; all-zero -> uniform fallback."""
    fitness = jnp.asarray(fitness, jnp.float32)
    w = jax.lax.switch(jnp.clip(transform, 0, len(TRANSFORMS) - 1), _TRANSFORM_FNS, fitness)
    fin = jnp.isfinite(fitness)
    fallback = jnp.where(jnp.any(fin), fin.astype(jnp.float32), jnp.ones_like(w))
    return jnp.where(jnp.sum(w) > 0, w, fallback)


def roulette(key, fitness: jax.Array, n: int, transform=0) -> jax.Array:
    """``n`` indices drawn with replacement, probability proportional to the
    roulette weights.  Inverse-CDF on the cumulative weights with
    ``searchsorted(side='left')`` of a draw in ``(0, total]``: an index of
    weight 0 shares the cumulative value of the one before it and is
    therefore never returned while some other index has weight."""
    w = roulette_weights(fitness, transform)
    cum = jnp.cumsum(w)
    total = cum[-1]
    r = total * (1.0 - uniform(key, (n,)))  # (0, total]
    idx = jnp.searchsorted(cum, r, side="left")
    return jnp.clip(idx, 0, fitness.shape[0] - 1).astype(jnp.int32)


def elite_indices(fitness: jax.Array, k: int = 1) -> jax.Array:
    """Indices of the ``k`` best individuals (non-finite = worst; ties go to
    the lower index)."""
    return jax.lax.top_k(sanitize(jnp.asarray(fitness, jnp.float32)), k)[1].astype(jnp.int32)
