"""Deterministic cores of the genetic operators: every random choice an argument, for exact tests."""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from gepjax._select import take
from gepjax.genome import GenomeSpec, Population

# The operators read a gene, or one of its domains, at a traced index as
# selects (a chain up to gepjax._select.CHAIN_MAX values, a one-hot sum
# beyond) up to this length, longer than the decoder's ONE_HOT_MAX: their
# reads sit inside vary's fused per-individual loops, where a batched gather
# runs as a scalar loop (``python -m benchmarks.xor_throughput``).  Longer
# arrays (a long Dw) are gathers.
OPERATOR_ONE_HOT_MAX = 64


def _take(x: jax.Array, idx) -> jax.Array:
    return take(x, idx, OPERATOR_ONE_HOT_MAX)


def _row(x: jax.Array, i) -> jax.Array:
    """``x[i]`` for a traced ``i`` as a masked sum: under ``vmap`` this stays
    an elementwise op instead of a batched gather (cheaper to compile)."""
    if x.shape[0] == 1:  # i is 0
        return x[0]
    mask = (jnp.arange(x.shape[0]) == i).reshape((-1,) + (1,) * (x.ndim - 1))
    return jnp.sum(jnp.where(mask, x, jnp.zeros_like(x)), axis=0)


def _put(x: jax.Array, i, start: int, n: int, values_at: Callable) -> jax.Array:
    """``x.at[i, start:start+n].set(values_at(jnp.arange(n)))`` as a
    ``where`` (no scatter under ``vmap``); ``start`` and ``n`` static.

    ``values_at(q)`` gives the new values at the segment's positions ``q``
    (an int vector).  It is called once, with every column's position
    clipped into the segment, so the new values come out at the row's full
    width: a segment written into a padded row makes XLA:CPU fuse a ``pad``
    into the operator's loop, which then runs scalar
    (``python -m benchmarks.xor_throughput``)."""
    G, L = x.shape
    cols = jnp.arange(L)
    inside = (cols >= start) & (cols < start + n)
    values = values_at(jnp.clip(cols - start, 0, n - 1))
    return jnp.where((jnp.arange(G) == i)[:, None] & inside[None, :], values[None, :], x)


def move_segment(domain: jax.Array, src_start, length, dst) -> jax.Array:
    """Move (not copy) ``domain[src_start : src_start+length]`` so that it
    starts at position ``dst`` of the result (Ferreira's Dw-specific
    transposition: "the transposon is deleted at the place of origin").

    ``domain`` ``(D,)``; ``dst`` in ``[0, D-length]`` is the insertion bond
    of the domain with the transposon removed.  Ferreira's example: Dw
    ``0571745736284668``, ``move_segment(dw, 11, 5, 4)`` gives
    ``0571846687457362``."""
    return _take(domain, _move_source(domain.shape[-1], src_start, length, dst, jnp.arange(domain.shape[-1])))


def _move_source(D: int, src_start, length, dst, p) -> jax.Array:
    """Where position ``p`` of :func:`move_segment`'s result reads the
    domain (``D`` long)."""

    def remainder(q):  # where the domain with the transposon cut out reads q
        return jnp.where(q < src_start, q, q + length)

    # Each position's source, then one read (a read per case would be three).
    src = jnp.where(p < dst, remainder(p), jnp.where(p < dst + length, src_start + p - dst, remainder(p - length)))
    return jnp.clip(src, 0, D - 1)


def is_transpose_at(genes: jax.Array, spec: GenomeSpec, src_gene, src_start, length, dst_gene, site) -> jax.Array:
    """IS transposition with every choice given.  ``genes`` ``(G, L)``.

    The transposon ``genes[src_gene, src_start : src_start+length]`` (inside
    the head+tail) is copied into the head of ``dst_gene`` before position
    ``site`` (``>= 1``: never the root); the head is shifted right and
    truncated to ``h``; tail and domains are untouched."""
    h = spec.head
    src = _row(genes, src_gene)
    head = _row(genes, dst_gene)[:h]

    def new_head(p):
        trans = _take(src, jnp.clip(src_start + p - site, 0, spec.expr_len - 1))
        shifted = _take(head, jnp.clip(p - length, 0, h - 1))
        return jnp.where(p < site, _take(head, p), jnp.where(p < site + length, trans, shifted))

    return _put(genes, dst_gene, 0, h, new_head)


def ris_transpose_at(genes: jax.Array, spec: GenomeSpec, gene, point, length) -> jax.Array:
    """RIS transposition with every choice given.  ``genes`` ``(G, L)``.

    From head position ``point`` the head of ``gene`` is scanned downstream
    to the first function; the ``length`` symbols starting there (clipped at
    the end of the tail) are copied to the root, the head shifted right and
    truncated to ``h``, the tail untouched.  No function found: no change
    (Ferreira, section 3.3.2)."""
    h, F = spec.head, spec.n_functions
    g = _row(genes, gene)
    head = g[:h]
    candidates = (head < F) & (jnp.arange(h) >= point)
    found = jnp.any(candidates)
    start = jnp.argmax(candidates)
    length = jnp.minimum(length, spec.expr_len - start)

    def new_head(p):
        trans = _take(g, jnp.clip(start + p, 0, spec.expr_len - 1))
        shifted = _take(head, jnp.clip(p - length, 0, h - 1))
        return jnp.where(found, jnp.where(p < length, trans, shifted), _take(head, p))

    return _put(genes, gene, 0, h, new_head)


def invert_at(genes: jax.Array, spec: GenomeSpec, gene, start, end) -> jax.Array:
    """Inversion: reverse ``genes[gene, start : end+1]`` (``start <= end <
    h``, inside the head; Ferreira, section 3.3.1)."""
    h = spec.head
    head = _row(genes, gene)[:h]

    def new_head(p):
        inside = (p >= start) & (p <= end)
        return _take(head, jnp.where(inside, jnp.clip(start + end - p, 0, h - 1), p))

    return _put(genes, gene, 0, h, new_head)


def gene_transpose_at(ind: Population, gene) -> Population:
    """Gene transposition: gene ``gene`` moves to the front, the genes before
    it shift one place back (Ferreira's definition in multigenic systems;
    paper section II).  The weight array travels with its gene."""
    G = ind.genes.shape[0]
    i = jnp.arange(G)
    perm = jnp.where(i == 0, gene, jnp.where(i <= gene, i - 1, i))

    def rows(x):  # x[perm] as selects (see _take)
        out = jnp.broadcast_to(x[0], x.shape)
        for j in range(1, G):
            out = jnp.where((perm == j)[:, None], x[j], out)
        return out

    return Population(rows(ind.genes), rows(ind.weights))


def one_point_at(a: Population, b: Population, cut) -> tuple[Population, Population]:
    """One-point recombination at flat position ``cut`` of the whole
    chromosome (genes concatenated, Dw/Dt included): positions ``>= cut``
    are exchanged.  Genes wholly on the exchanged side take their weight
    arrays with them; a gene cut in the middle keeps its own array."""
    return _exchange(a, b, cut, a.genes.size)


def two_point_at(a: Population, b: Population, start, stop) -> tuple[Population, Population]:
    """Two-point recombination: flat positions ``start <= p < stop`` are
    exchanged; genes wholly inside take their arrays, a gene cut in the
    middle keeps its own."""
    return _exchange(a, b, start, stop)


def _exchange(a, b, start, stop):
    G, L = a.genes.shape
    flat = jnp.arange(G * L).reshape(G, L)
    swap = (flat >= start) & (flat < stop)
    gene_start = jnp.arange(G) * L
    wswap = ((gene_start >= start) & (gene_start + L <= stop))[:, None]
    ga = jnp.where(swap, b.genes, a.genes)
    gb = jnp.where(swap, a.genes, b.genes)
    wa = jnp.where(wswap, b.weights, a.weights)
    wb = jnp.where(wswap, a.weights, b.weights)
    return Population(ga, wa), Population(gb, wb)


def gene_recombine_at(a: Population, b: Population, gene) -> tuple[Population, Population]:
    """Gene recombination: gene ``gene`` (with its weight array) is exchanged
    between the two chromosomes."""
    G = a.genes.shape[0]
    sel = (jnp.arange(G) == gene)[:, None]
    return (
        Population(jnp.where(sel, b.genes, a.genes), jnp.where(sel, b.weights, a.weights)),
        Population(jnp.where(sel, a.genes, b.genes), jnp.where(sel, a.weights, b.weights)),
    )
