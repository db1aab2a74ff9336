"""Generated rooms: closed, connected, a proper start, covered by the
hand-written follower (one vmapped rollout over 200 stacked rooms), and
deterministic; named sets through load_room / load_rooms."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims.wallfollow import (
    MapError,
    generate_room,
    generate_room_info,
    generate_rooms,
    load_room,
    load_rooms,
    rollout,
    room_from_map,
    sim_params,
    stack_rooms,
)
from sims.wallfollow import generate as gen
from sims.wallfollow.follower import DEFAULT_GAINS
from sims.wallfollow.rooms import HEADINGS

from ._helpers import follower

N_SEEDS = 200
# Marker -> (row, col) offsets of the cell on the robot's right and ahead.
RIGHT_AHEAD = {">": ((1, 0), (0, 1)), "^": ((0, 1), (-1, 0)), "<": ((-1, 0), (0, -1)), "v": ((0, -1), (1, 0))}


@pytest.fixture(scope="module")
def generated():
    return generate_rooms(range(N_SEEDS))


def flood(free, start):
    seen = {start}
    stack = [start]
    while stack:
        r, c = stack.pop()
        for rc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if free[rc] and rc not in seen:
                seen.add(rc)
                stack.append(rc)
    return seen


def test_rooms_are_closed_connected_and_start_along_a_wall(generated):
    for g in generated:
        lines = g.text.splitlines()
        grid = np.array([list(line) for line in lines])
        assert grid.shape[0] <= gen.BOX and grid.shape[1] <= gen.BOX
        assert set(np.unique(grid)) <= set("#.>^<v")
        free = grid != "#"
        assert not free[0].any() and not free[-1].any() and not free[:, 0].any() and not free[:, -1].any()
        ((sr, sc),) = np.argwhere(np.isin(grid, list(HEADINGS)))
        assert len(flood(free, (sr, sc))) == free.sum()
        room = room_from_map(g.text)  # validates closed and connected too
        assert room.wall_adjacent[sr, sc]
        (rr, rc), (ar, ac) = RIGHT_AHEAD[grid[sr, sc]]
        assert grid[sr + rr, sc + rc] == "#" and free[sr + ar, sc + ac] and grid[sr + ar + rr, sc + ac + rc] == "#"
        room.arrays(**gen.LAYOUT)  # fits the common layout


@functools.lru_cache(maxsize=None)
def covered_fn():
    one = lambda g, room, p: rollout(follower, g, room, p, 1000).covered  # noqa: E731
    return jax.jit(jax.vmap(one, in_axes=(None, 0, None)))


def test_follower_covers_every_room_in_one_vmapped_rollout(generated):
    rooms = [g.room() for g in generated]
    stacked = stack_rooms(rooms, **gen.LAYOUT)
    covered = np.asarray(covered_fn()(jnp.asarray(DEFAULT_GAINS, jnp.float32), stacked, sim_params()))
    np.testing.assert_array_equal(covered, [r.wall_adjacent_count for r in rooms])
    redraws = np.array([g.redraws for g in generated])
    print(
        f"\nredraws over {N_SEEDS} seeds: {redraws.sum()} ({redraws.mean():.3f} per room), "
        f"{(redraws > 0).sum()} rooms redrawn"
    )
    assert redraws.mean() < 0.5
    # Some variety: sizes and features differ.
    assert len({r.shape for r in rooms}) > 20 and len({len(r.segments) for r in rooms}) > 3


def test_deterministic_and_independent_of_the_batch(generated):
    gen._CACHE.clear()
    again = generate_rooms([17, 3, 17])
    assert [g.text for g in again] == [generated[17].text, generated[3].text, generated[17].text]
    gen._CACHE.clear()
    assert generate_room(3) == generated[3].text
    assert generate_room_info(3).redraws == generated[3].redraws
    assert len({g.text for g in generated}) == N_SEEDS


def test_a_redrawn_seed_skips_its_rejected_candidates(generated):
    g = next(g for g in generated if g.redraws > 0)
    first = gen.draw_candidate(g.seed, 0)
    assert first != g.text
    assert gen.draw_candidate(g.seed, g.redraws) == g.text


def test_named_sets(generated, tmp_path):
    rooms = load_rooms("generated:0-7")
    assert [r.name for r in rooms] == [f"generated:{i}" for i in range(8)]
    assert [r.free.tolist() for r in rooms] == [room_from_map(g.text).free.tolist() for g in generated[:8]]
    room = load_room("generated:3")
    assert room.name == "generated:3" and np.array_equal(room.free, rooms[3].free)
    names = [r.name for r in load_rooms(["env1", "generated:1,4-5"])]
    assert names == ["env1", "generated:1", "generated:4", "generated:5"]
    for i in (2, 0):
        (tmp_path / f"room{i}.txt").write_text(generated[i].text)
    (tmp_path / "notes.md").write_text("not a map")
    assert [r.name for r in load_rooms(tmp_path)] == ["room0", "room2"]
    for bad in ("generated:", "generated:5-2", "generated:a", "generated:-1"):
        with pytest.raises(MapError):
            load_rooms(bad)
    with pytest.raises(MapError, match="load_rooms"):
        load_room("generated:0-1")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MapError, match="no map files"):
        load_rooms(tmp_path / "empty")


def test_options():
    text = generate_room(1, rows=9, cols=12, protrusions=0, notches=0)
    grid = text.splitlines()
    assert len(grid) == 9 and len(grid[0]) == 12
    assert all(set(line[1:-1]) <= set(".>^<v") for line in grid[1:-1])  # a plain rectangle
    for kwargs in (dict(rows=30), dict(cols=(12, 8)), dict(rows=3), dict(pillars=-1), dict(notches="many")):
        with pytest.raises(ValueError):
            generate_room(0, **kwargs)
    with pytest.raises(TypeError):
        generate_room_info(0, doors=2)
    with pytest.raises(ValueError):
        generate_room(-1)


def test_pillars_touch_the_outer_ring():
    infos = generate_rooms([0, 2], pillars=1)
    found = 0
    for g in infos:
        room = g.room()
        exterior = gen._exterior(room.free)
        pillar = ~room.free & ~exterior
        if not pillar.any():
            continue
        found += 1
        # One or two free cells between the pillar and the outer wall, and
        # none of its 8 neighbours a wall.
        assert gen._chebyshev_to(exterior)[pillar].min() in (2, 3)
        assert gen._chebyshev_to(~room.free & ~pillar)[pillar].min() >= 2
        assert gen.follower_coverage([room])[0] == room.wall_adjacent_count
    assert found > 0
