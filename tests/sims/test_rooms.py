"""Rooms: parsing, validation, geometry, wall-adjacent cells (Table I), padding."""

import math

import numpy as np
import pytest

from sims.wallfollow import CELL_FREE, CELL_WALL, CELL_WALL_ADJACENT, MapError, load_room, room_from_map, stack_rooms

from ._helpers import builtin, random_rooms

SMALL = """
#####
#>..#
#...#
#####
"""


@pytest.mark.parametrize("name, count", [("env1", 72), ("env2", 76)])
def test_builtin_rooms_match_table_i(name, count):
    room = builtin(name)
    assert room.wall_adjacent_count == count
    assert room.max_fitness == count
    assert room.wall_adjacent.dtype == bool and room.wall_adjacent.shape == room.free.shape


def test_builtin_geometry():
    env1, env2 = builtin("env1"), builtin("env2")
    assert env1.shape == (21, 21) and env2.shape == (21, 19)
    # Start: row 19, column 2, heading east, at the cell centre.
    for room in (env1, env2):
        np.testing.assert_allclose(room.start, [2.5, 1.5, 0.0])
        assert room.start_cell == (19, 2)
    assert len(env1.segments) == 4
    assert len(env2.segments) == 12
    # env1's walls are the square [1, 20]^2.
    xs = env1.segments[:, [0, 2]]
    ys = env1.segments[:, [1, 3]]
    assert xs.min() == 1 and xs.max() == 20 and ys.min() == 1 and ys.max() == 20
    # env2's protrusions: column 6 up from the south wall (rows 18-19 -> y in
    # [1, 3]), column 12 down from the north wall (rows 1-2 -> y in [18, 20]).
    segs = {tuple(s) for s in env2.segments.tolist()}
    assert (6.0, 3.0, 7.0, 3.0) in segs and (12.0, 18.0, 13.0, 18.0) in segs
    assert (6.0, 1.0, 6.0, 3.0) in segs and (13.0, 18.0, 13.0, 20.0) in segs
    np.testing.assert_array_equal(np.sort(env2.corners, axis=0), np.sort([[6, 3], [7, 3], [12, 18], [13, 18]], axis=0))
    assert len(env1.corners) == 0


def test_segments_are_boundaries_and_merged():
    room = room_from_map(SMALL)
    # Free block x in [1, 4], y in [1, 3]: four maximal segments.
    got = sorted(map(tuple, room.segments.tolist()))
    assert got == sorted([(1.0, 3.0, 4.0, 3.0), (1.0, 1.0, 4.0, 1.0), (1.0, 1.0, 1.0, 3.0), (4.0, 1.0, 4.0, 3.0)])
    # Every free cell of this 3x2 block is wall-adjacent.
    assert room.wall_adjacent_count == 6


def test_cell_coordinates_and_headings():
    text = SMALL.replace(">", "v")
    room = room_from_map(text)
    assert room.start[2] == pytest.approx(-math.pi / 2)
    # Row 1 of a 4-row map covers y in [2, 3]; column 1 covers x in [1, 2].
    assert room.cell_of(1.5, 2.5) == (1, 1)
    assert room.cell_of(3.99, 1.01) == (2, 3)
    for marker, theta in zip(">^<v", (0.0, math.pi / 2, math.pi, -math.pi / 2)):
        assert room_from_map(SMALL.replace(">", marker)).start[2] == pytest.approx(theta)


def test_cell_classes():
    room = builtin("env2")
    cls = room.cell_class
    assert (cls == CELL_WALL_ADJACENT).sum() == 76
    assert (cls == CELL_WALL).sum() == (~room.free).sum()
    assert (cls == CELL_FREE).sum() == room.free.sum() - 76
    # Cells next to the protrusions are wall-adjacent, e.g. above the south one.
    assert room.wall_adjacent[17, 6] and room.wall_adjacent[17, 5] and room.wall_adjacent[17, 7]
    assert not room.wall_adjacent[16, 6]


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("#####\n#>.x#\n#####", "unknown character 'x' at row 1, column 3"),
        ("#####\n#>..#\n####", "ragged map: row 2"),
        ("#####\n#...#\n#####", "no start marker"),
        ("#####\n#>.<#\n#####", "several start markers: row 1, column 1, row 1, column 3"),
        ("#####\n#>...\n#####", "map not closed: free cell on the border at row 1, column 4"),
        ("#.###\n#>..#\n#####", "map not closed: free cell on the border at row 0, column 1"),
        ("######\n#>.#.#\n######", "free cell at row 1, column 4 is not connected"),
        # Diagonal contact does not connect (4-connectivity).
        ("#####\n#>###\n##..#\n#####", "free cell at row 2, column 2 is not connected"),
        ("", "empty map"),
    ],
)
def test_map_validation_names_row_and_column(text, fragment):
    with pytest.raises(MapError, match=None) as err:
        room_from_map(text)
    assert fragment in str(err.value)


def test_load_room_from_path_and_unknown(tmp_path):
    path = tmp_path / "tiny.txt"
    path.write_text(SMALL)
    room = load_room(str(path))
    assert room.name == "tiny" and room.wall_adjacent_count == 6
    with pytest.raises(MapError, match="unknown room"):
        load_room("env3")


def test_arrays_padding_and_errors():
    env2 = builtin("env2")
    a = env2.arrays()
    assert a.walls.shape == (2, 8, 3) and a.corners.shape == (8, 2)
    assert a.cell_class.shape == (21, 19)
    assert float(a.max_fitness) == 76
    tight = env2.arrays(None)
    assert tight.walls.shape == (2, 6, 3) and tight.corners.shape == (4, 2)
    with pytest.raises(ValueError, match="max_segments"):
        env2.arrays(max_segments=8)
    with pytest.raises(ValueError, match="smaller than"):
        env2.arrays(grid_shape=(5, 5))
    # Cell classes are stored bottom-up: row i = floor(y).
    np.testing.assert_array_equal(np.asarray(a.cell_class)[::-1], env2.cell_class)
    # Bit sets hold exactly the wall-adjacent and the other free cells.

    def popcount(words):
        return sum(bin(int(w)).count("1") for w in np.asarray(words))

    assert popcount(a.adjacent_bits) == 76
    assert popcount(a.free_bits) == env2.free.sum() - 76


def test_stack_rooms_pads_to_common_shapes():
    rooms = [builtin("env1"), builtin("env2")] + random_rooms(2, seed=3)
    stacked = stack_rooms(rooms, max_segments=64, grid_shape=(21, 21))
    assert stacked.walls.shape == (4, 2, 32, 3)
    assert stacked.cell_class.shape == (4, 21, 21)
    np.testing.assert_array_equal(np.asarray(stacked.max_fitness), [r.max_fitness for r in rooms])
    auto = stack_rooms(rooms[:2], max_segments=None)
    assert auto.walls.shape == (2, 2, 6, 3) and auto.cell_class.shape == (2, 21, 21)


def test_random_maps_are_valid():
    for room in random_rooms(20, seed=0):
        assert room.free[room.start_cell]
        assert room.wall_adjacent_count <= room.free.sum()
        # Every segment lies on the grid and is axis-aligned.
        s = room.segments
        assert np.all((s[:, 0] == s[:, 2]) | (s[:, 1] == s[:, 3]))
        assert np.all(s == np.round(s))


def test_errors_are_sim_errors_with_field_first():
    from sims.wallfollow import SimError, SimParamsError, sim_params

    assert issubclass(MapError, SimError) and issubclass(SimParamsError, SimError) and issubclass(SimError, ValueError)
    with pytest.raises(SimParamsError) as err:
        sim_params(dt=0.0)
    assert (err.value.field, str(err.value)) == ("dt", "dt must be > 0.0, got 0.0")
    e = SimParamsError("radius", "radius must be > 0")
    assert (e.field, e.message, str(e)) == ("radius", "radius must be > 0", "radius must be > 0")
    with pytest.raises(MapError) as err:
        room_from_map("")
    assert (err.value.field, str(err.value)) == (None, "empty map")


def test_the_parser_knows_no_names_or_generation():
    """rooms.py parses maps; roomnames.py, above it and generate.py, resolves
    names."""
    import ast
    import pathlib

    import sims.wallfollow.rooms as rooms_mod

    tree = ast.parse(pathlib.Path(rooms_mod.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not {m for m in imported if m and ("generate" in m or "roomnames" in m)}
    assert not hasattr(rooms_mod, "load_room") and not hasattr(rooms_mod, "load_rooms")


def test_load_rooms_named_and_room_objects(tmp_path):
    from sims.wallfollow import NamedRoom, load_rooms

    for stem in ("b", "a"):
        (tmp_path / f"{stem}.txt").write_text(SMALL)
    tiny = room_from_map(SMALL, name="tiny")
    got = load_rooms(["env1", str(tmp_path), tiny, str(tmp_path / "a.txt")], named=True)
    assert all(isinstance(g, NamedRoom) for g in got)
    assert [g.name for g in got] == [
        "env1",
        str(tmp_path / "a.txt"),
        str(tmp_path / "b.txt"),
        "tiny",
        str(tmp_path / "a.txt"),
    ]
    assert got[3].room is tiny
    # every name loads its room again, and named=False gives the bare rooms
    assert [load_room(g.name).name for g in got if g.room is not tiny] == ["env1", "a", "b", "a"]
    assert [r.name for r in load_rooms(tmp_path)] == ["a", "b"]
    assert load_rooms(tiny) == [tiny]
