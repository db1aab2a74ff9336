"""The paper's fitness, equation (8), over packed visited-cell bit sets.

Equation (8) with docs/design.md's reading: a cell is visited when it
holds the robot's centre at the start or at the end of a step; +1 per
wall-adjacent cell visited (the start cell counts), ``-C`` per blocked step,
``-Wp`` per visited free cell that is not wall-adjacent, and ``-Wp`` (the
stationary penalty) once when the robot never leaves its start cell.

Because every term counts *distinct* cells, the rollout carries only a set
of visited cells (uint32 words, one bit per cell of the padded grid) and the
number of blocked steps; the fitness is a popcount at the end.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .rooms import WORD_BITS, RoomArrays


def cell_bit(x, y, grid_cols: int, n_words: int):
    """(n_words,) uint32 with the single bit of the cell holding ``(x, y)``.

    Flat index ``floor(y) * Cp + floor(x)`` (``RoomArrays``' bottom-up
    layout); built by comparison with an iota, so no scatter per step."""
    # Unsigned shifts and masks: positions are never negative, and signed
    # // and % cost XLA extra sign fix-ups in the per-word loop.
    cell = (jnp.floor(y) * grid_cols + jnp.floor(x)).astype(jnp.uint32)
    word = jnp.right_shift(cell, jnp.uint32(5))
    bit = jnp.left_shift(jnp.uint32(1), jnp.bitwise_and(cell, jnp.uint32(WORD_BITS - 1)))
    return jnp.where(jnp.arange(n_words, dtype=jnp.uint32) == word, bit, jnp.uint32(0))


def _popcount(words):
    return jnp.sum(jax.lax.population_count(words).astype(jnp.int32))


def cell_counts(visited, room: RoomArrays):
    """``(covered, wandering, stationary)`` from a visited bit set.

    covered: int32 wall-adjacent cells visited; wandering: int32 other free
    cells visited; stationary: bool, only one cell ever visited (the start
    cell: the robot's centre is always in a free cell)."""
    covered = _popcount(visited & room.adjacent_bits)
    wandering = _popcount(visited & room.free_bits)
    stationary = _popcount(visited) <= 1
    return covered, wandering, stationary


def fitness(covered, collisions, wandering, stationary, params):
    """Equation (8): ``covered - C collisions - Wp wandering - Wp' stationary``
    as f32 (``params``: ``SimParams``)."""
    return (
        covered.astype(jnp.float32)
        - params.collision_penalty * collisions.astype(jnp.float32)
        - params.wander_penalty * wandering.astype(jnp.float32)
        - params.stationary_penalty * stationary.astype(jnp.float32)
    )
