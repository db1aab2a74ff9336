"""Shared helpers for the simulator tests: random maps, random valid poses,
controllers in JAX and NumPy form, and compiled functions cached for the
whole session (compiling is most of the suite's cost on a 2-core machine)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from sims.wallfollow import load_room, reference, room_from_map, sense, sim_params, step_robot
from sims.wallfollow.follower import wall_follower

# Random maps are padded to one grid and one wall count so that a single
# compiled function serves them all.
RANDOM_GRID = (12, 12)
RANDOM_MAX_SEGMENTS = 96


@functools.lru_cache(maxsize=None)
def builtin(name):
    return load_room(name)


def random_map_text(rng: np.random.Generator, wall_p: float | None = None) -> str:
    """A valid map: closed border, random interior walls, and only the free
    component 4-connected to a random start (the rest filled with walls)."""
    while True:
        rows, cols = rng.integers(5, RANDOM_GRID[0] + 1), rng.integers(5, RANDOM_GRID[1] + 1)
        p = rng.uniform(0.05, 0.3) if wall_p is None else wall_p
        free = rng.random((rows, cols)) >= p
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
        cells = np.argwhere(free)
        if len(cells) < 3:
            continue
        sr, sc = cells[rng.integers(len(cells))]
        keep = np.zeros_like(free)
        stack = [(sr, sc)]
        keep[sr, sc] = True
        while stack:
            r, c = stack.pop()
            for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if free[rr, cc] and not keep[rr, cc]:
                    keep[rr, cc] = True
                    stack.append((rr, cc))
        if keep.sum() < 3:
            continue
        grid = np.where(keep, ".", "#")
        grid[sr, sc] = ">^<v"[rng.integers(4)]
        return "\n".join("".join(row) for row in grid)


def random_rooms(n: int, seed: int):
    rng = np.random.default_rng(seed)
    return [room_from_map(random_map_text(rng), name=f"random{seed}_{i}") for i in range(n)]


def random_valid_poses(room, n: int, rng: np.random.Generator, radius: float = 0.3) -> np.ndarray:
    """(n, 3) poses whose disc is clear of every wall (float64)."""
    free = np.argwhere(room.free)
    n_rows = room.shape[0]
    out = []
    while len(out) < n:
        r, c = free[rng.integers(len(free))]
        x = c + rng.uniform(0.0, 1.0)
        y = n_rows - 1 - r + rng.uniform(0.0, 1.0)
        if reference.disc_clear(room, x, y, radius + 1e-3):
            out.append((x, y, rng.uniform(-np.pi, np.pi)))
    return np.array(out)


# ---------------------------------------------------------------------------
# Controllers (JAX, static callables) and their float64 NumPy twins.


def follower(gains, readings):
    return wall_follower(gains, readings)


def tanh_linear(w, readings):
    """Random linear controller: ``2 tanh(W r + b)``, ``w`` (2, 9)."""
    return 2.0 * jnp.tanh(w[:, :8] @ readings + w[:, 8])


def tanh_linear_numpy(w):
    w = np.asarray(w, np.float64)
    return lambda r: 2.0 * np.tanh(w[:, :8] @ r + w[:, 8])


def constant(v, readings):
    """Constant wheel speeds ``v`` (2,) (readings ignored)."""
    return v + 0.0 * readings[0]


# ---------------------------------------------------------------------------
# Compiled functions, cached per shape signature.


@functools.lru_cache(maxsize=None)
def batched_rollout(controller, n_steps: int, trajectory: bool = True):
    """jit(vmap(rollout)) over controller states, room and params shared."""
    from sims.wallfollow import rollout

    run = functools.partial(rollout, controller, n_steps=n_steps, trajectory=trajectory)
    return jax.jit(jax.vmap(run, in_axes=(0, None, None)))


@functools.lru_cache(maxsize=None)
def batched_sense():
    """jit(vmap(sense)) over poses; room arrays and params shared."""
    return jax.jit(jax.vmap(lambda room, pose, params: sense(room, pose, params), in_axes=(None, 0, None)))


@functools.lru_cache(maxsize=None)
def batched_step():
    """jit(vmap(step_robot)) over poses and wheel speeds."""

    def one(room, params, pose, wheels):
        return step_robot(room, params, pose[0], pose[1], pose[2], wheels[0], wheels[1])

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)))


def default_params():
    return sim_params()
