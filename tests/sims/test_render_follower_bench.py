"""Rendering (PNG, GIF), the hand-written wall follower, and the benchmark script."""

import jax
import jax.numpy as jnp
import numpy as np
from PIL import Image

from benchmarks import sim_bench as bench
from sims.wallfollow import reference
from sims.wallfollow.follower import DEFAULT_GAINS, default_gains, steps_to_max, wall_follower, wall_follower_numpy
from sims.wallfollow.render import animate_rollout, draw_room, save_room_figure

from ._helpers import builtin, random_valid_poses


def test_room_figure_and_gif(tmp_path):
    room = builtin("env2")
    traj = reference.run(room, wall_follower_numpy(), 120).trajectory
    png = save_room_figure(room, tmp_path / "env2.png", trajectory=traj)
    with Image.open(png) as im:
        assert im.size[0] > 200 and im.size[1] > 200
    gif = animate_rollout(room, traj, tmp_path / "env2.gif", stride=30, dpi=30)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 5  # steps 0, 30, 60, 90, 120
    ax = draw_room(builtin("env1"), visited=builtin("env1").wall_adjacent)
    assert ax.get_xlim() == (0.0, 21.0)


def test_follower_speeds_within_two_and_numpy_twin():
    room = builtin("env2")
    readings = np.array([reference.sense(room, p) for p in random_valid_poses(room, 300, np.random.default_rng(4))])
    readings = np.concatenate([readings, np.zeros((1, 8)), np.full((1, 8), 1.5)])
    got = np.asarray(
        jax.jit(jax.vmap(wall_follower, in_axes=(None, 0)))(default_gains(), jnp.asarray(readings, jnp.float32))
    )
    assert np.abs(got).max() <= 2.0 + 1e-6
    want = np.array([wall_follower_numpy()(r) for r in readings])
    np.testing.assert_allclose(got, want, atol=1e-5)
    slow = np.asarray(
        jax.vmap(wall_follower, in_axes=(None, 0))(default_gains(1.0), jnp.asarray(readings, jnp.float32))
    )
    assert np.abs(slow).max() <= 1.0 + 1e-6


def test_steps_to_max():
    # The follower reaches the maximum after 698 and 739 steps (34.9 s, 36.95 s).
    assert steps_to_max(builtin("env1")) == (698, 72.0)
    assert steps_to_max(builtin("env2")) == (739, 76.0)
    assert len(DEFAULT_GAINS) == 7


def test_bench_smoke():
    compile_s, best, median, mean_fit = bench.time_jax(builtin("env1"), "mlp", 8, 20, None, 1, 1)
    assert compile_s > 0 and 0 < best <= median and np.isfinite(mean_fit)
    assert bench.time_reference(builtin("env1"), "follower", 1, 20) > 0


def test_a_long_corridor_draws_a_figure_of_bounded_height(tmp_path):
    from sims.wallfollow import room_from_map
    from sims.wallfollow.render import MAX_ASPECT, new_figure

    room = room_from_map("#####\n#>..#\n" + "#...#\n" * 600 + "#####\n", name="corridor")
    fig, _ = new_figure(room, width=6.0)
    assert fig.get_size_inches()[1] <= 6.0 * MAX_ASPECT + 0.9
    ax = draw_room(room, legend=False)
    ticks = ax.get_yticks()
    inches_per_metre = (ax.figure.get_size_inches()[1] - 0.9) / room.shape[0]
    assert (ticks[1] - ticks[0]) * inches_per_metre >= 0.5 and ticks[1] - ticks[0] in (10, 20, 25, 50)
    # The paper's rooms keep a tick every 5 m and their own aspect.
    fig, _ = new_figure(builtin("env2"), width=6.0)
    assert np.allclose(fig.get_size_inches(), (6.0, 6.0 * 21 / 19 + 0.9))
