"""Per-cell wall lists (``sims.wallfollow.cull``): the same readings and the
same runs, bit for bit, as testing every ray against every wall."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import cull, geometry, load_room, load_rooms, rollout_batch, room_from_map, sim_params, stack_rooms
from sims.wallfollow.generate import draw_candidate
from sims.wallfollow.geometry import readings_from_distances, sincos

from ._helpers import tanh_linear

REACH = 0.3 + 1.5
GRID = (21, 21)


def _bits(a):
    return np.asarray(a, np.float32).view(np.uint32)


@functools.lru_cache(maxsize=None)
def dense_rooms():
    """Rooms with more walls than the default generator makes (24-52
    segments), drawn without the follower check."""
    texts = (draw_candidate(s, 0, rows=21, cols=21, protrusions=(6, 16), notches=(3, 8)) for s in (2, 11, 13, 17))
    return [room_from_map(t, name=f"dense{i}") for i, t in enumerate(texts)]


@functools.lru_cache(maxsize=None)
def sensing_fn():
    def one(room, x, y, theta):
        sin_t, cos_t = sincos(theta)
        brute = geometry.ray_distances(x, y, cos_t, sin_t, room.walls)
        culled = cull.cell_ray_distances(x, y, cos_t, sin_t, room)
        return brute, culled

    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, 0, 0))))


def _poses(rooms, n, seed):
    """``(R, n)`` x, y, theta anywhere in each map (wall cells too), an
    eighth on vertical grid lines, an eighth on horizontal ones, and a
    tenth of the headings on multiples of pi/4 (rays along the walls)."""
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for r in rooms:
        rows, cols = r.shape
        x, y = rng.uniform(0, cols, n), rng.uniform(0, rows, n)
        x[: n // 8] = np.floor(x[: n // 8])
        y[n // 8 : n // 4] = np.floor(y[n // 8 : n // 4])
        xs.append(x)
        ys.append(y)
    theta = rng.uniform(-np.pi, np.pi, (len(rooms), n))
    theta[:, : n // 10] = (np.pi / 4) * rng.integers(-4, 4, (len(rooms), n // 10))
    return (jnp.asarray(np.array(v), jnp.float32) for v in (xs, ys, theta))


def _check_sensing(rooms, n, seed):
    stacked = cull.with_cells(stack_rooms(rooms, None, GRID), REACH)
    brute, culled = sensing_fn()(stacked, *_poses(rooms, n, seed))
    np.testing.assert_array_equal(
        _bits(readings_from_distances(culled, 0.3, 1.5)), _bits(readings_from_distances(brute, 0.3, 1.5))
    )
    near = np.asarray(brute) <= REACH
    np.testing.assert_array_equal(_bits(culled)[near], _bits(brute)[near])
    assert np.all(np.asarray(culled) >= np.asarray(brute))
    return stacked


def test_sensing_bit_identical_on_200_generated_rooms():
    rooms = load_rooms("generated:0-199")
    stacked = _check_sensing(rooms, 500, seed=0)
    assert stacked.cells.shape[-2] < stacked.walls.shape[-2]


def test_sensing_bit_identical_in_dense_and_builtin_rooms():
    rooms = dense_rooms() + [load_room("env1"), load_room("env2")]
    _check_sensing(rooms, 4000, seed=1)


def test_sensing_with_a_room_per_robot():
    """The batching rule's other case: rooms batched with the robots."""
    rooms = load_rooms("generated:190-199") + dense_rooms()
    stacked = cull.with_cells(stack_rooms(rooms, None, GRID), REACH)
    x, y, theta = (v[:, 0] for v in _poses(rooms, 8, seed=3))

    def one(room, x, y, theta):
        sin_t, cos_t = sincos(theta)
        return geometry.ray_distances(x, y, cos_t, sin_t, room.walls), cull.cell_ray_distances(x, y, cos_t, sin_t, room)

    brute, culled = jax.jit(jax.vmap(one))(stacked, x, y, theta)
    np.testing.assert_array_equal(
        _bits(readings_from_distances(culled, 0.3, 1.5)), _bits(readings_from_distances(brute, 0.3, 1.5))
    )


@functools.lru_cache(maxsize=None)
def run_fn(n_steps):
    return jax.jit(lambda w, room, params: rollout_batch(tanh_linear, w, room, params, n_steps, trajectory=True))


@pytest.mark.parametrize("room", ["generated:197", "generated:68", "env2", "dense"])
def test_rollout_identical(room):
    r = dense_rooms()[2] if room == "dense" else load_room(room)
    plain = r.arrays(None)
    culled = cull.with_cells(plain, REACH)
    w = jax.random.normal(jax.random.key(3), (48, 2, 9)) * 3.0
    params = sim_params()
    a, b = (run_fn(300)(w, arr, params) for arr in (plain, culled))
    for name, x, y in zip(a._fields, a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)


def test_noise_uses_every_wall():
    """Noise is added before the clip, so a noisy run tests every wall: with
    the lists it equals the run without them."""
    r = dense_rooms()[1]
    plain = r.arrays(None)
    culled = cull.with_cells(plain, REACH)
    w = jax.random.normal(jax.random.key(4), (16, 2, 9))
    params = sim_params(sensor_noise=0.05)
    fn = jax.jit(lambda w, room: rollout_batch(tanh_linear, w, room, params, 200, key=jax.random.key(5)))
    np.testing.assert_array_equal(np.asarray(fn(w, plain).fitness), np.asarray(fn(w, culled).fitness))


def test_padding_wall_is_never_hit():
    pad = jnp.broadcast_to(jnp.asarray(cull.PAD_WALL, jnp.float32), (2, 3, 3))
    x, y = jnp.float32(2.5), jnp.float32(3.5)
    for theta in np.linspace(-np.pi, np.pi, 17):
        s, c = sincos(jnp.float32(theta))
        assert np.all(np.asarray(geometry.ray_distances(x, y, c, s, pad)) == geometry.NO_HIT)
    corners = jnp.asarray([[0.0, -1000.0]], jnp.float32)
    x1, y1 = jnp.float32(-1001.0), jnp.float32(5.0)  # a chord across the padding's line x = -1000
    assert not geometry.swept_disc_hits(x, y, x1, y1, *geometry.chord_terms(x, y, x1, y1), pad, corners, 0.3)
    assert not geometry.disc_hits(jnp.float32(-1000.0), jnp.float32(-1000.0), pad, 0.3)


def test_slot_padding_keeps_collisions(monkeypatch):
    """The collision kernels pad the wall slots to a multiple of eight; the
    hits are those of the unpadded walls."""
    room = dense_rooms()[0]
    arrays = room.arrays(None)
    assert arrays.walls.shape[1] % geometry.SLOT_MULTIPLE and arrays.corners.shape[0] % geometry.SLOT_MULTIPLE
    rng = np.random.default_rng(2)
    x0, y0 = (jnp.asarray(rng.uniform(1, 20, 3000), jnp.float32) for _ in range(2))
    dx, dy = (jnp.asarray(rng.normal(0, 0.5, 3000), jnp.float32) for _ in range(2))
    x1, y1 = x0 + dx, y0 + dy

    def hits():
        swept = jax.vmap(
            lambda a, b, c, d: geometry.swept_disc_hits(
                a, b, c, d, *geometry.chord_terms(a, b, c, d), arrays.walls, arrays.corners, 0.3
            )
        )(x0, y0, x1, y1)
        disc = jax.vmap(lambda c, d: geometry.disc_hits(c, d, arrays.walls, 0.3))(x1, y1)
        return np.asarray(swept), np.asarray(disc)

    padded = hits()
    monkeypatch.setattr(geometry, "SLOT_MULTIPLE", 1000)
    plain = hits()
    assert padded[0].any() and not padded[0].all()
    np.testing.assert_array_equal(padded[0], plain[0])
    np.testing.assert_array_equal(padded[1], plain[1])


def test_auto_cells_and_per_cell():
    for name in ("env1", "env2", "generated:197"):
        assert cull.auto_cells(load_room(name).arrays(None), REACH).cells is None
    dense = dense_rooms()[3].arrays(None)
    auto = cull.auto_cells(dense, REACH)
    assert auto.cells is not None and auto.cells.shape[-2] < dense.walls.shape[-2]
    assert auto.cells.shape[:2] == (21 * 21, 2)
    with pytest.raises(ValueError, match="per_cell"):
        cull.cell_walls(dense, REACH, per_cell=1)
    assert cull.cell_walls(dense, REACH, per_cell=9).shape[2] == 9


def test_task_adds_lists_to_dense_rooms(tmp_path):
    from gepjax.experiments import sweep as sweeps
    from gepjax.problems.wallfollow import task

    path = tmp_path / "dense.txt"
    path.write_text(draw_candidate(17, 0, rows=21, cols=21, protrusions=(6, 16), notches=(3, 8)))
    cfg = sweeps.resolve("configs/gepnn-ramp.toml", [f"rooms=['{path}', 'env2']"])
    insts = task.instances(cfg)
    assert all(i.params.room.cells is not None for i in insts)
    cfg = sweeps.resolve("configs/gepnn-ramp.toml", ["rooms=['env2', 'generated:197']"])
    assert all(i.params.room.cells is None for i in task.instances(cfg))
