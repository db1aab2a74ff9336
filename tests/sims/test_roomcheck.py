"""Rooms the robot cannot use, maps beyond the simulator's limits, and room
paths that are not map files: each refused in one line naming the row and
column, the limit, or what the path is."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from sims.wallfollow import MapError, load_room, load_rooms, room_from_map, roomcheck
from sims.wallfollow.roomnames import MAX_SEED, parse_generated

ONE_CELL = "###\n#>#\n###\n"
TWO_CELLS = "####\n#>.#\n####\n"


def test_a_one_cell_room_is_refused_naming_the_start():
    with pytest.raises(MapError, match=r"cannot leave its start cell at row 1, column 1") as e:
        room_from_map(ONE_CELL, name="one")
    assert "'one'" in str(e.value) and "\n" not in str(e.value)


def test_two_free_cells_side_by_side_are_enough():
    room = room_from_map(TWO_CELLS)
    assert room.max_fitness == 2


def test_the_parser_alone_still_reads_a_one_cell_room():
    room = room_from_map(ONE_CELL, check=False)
    assert room.free.sum() == 1


def test_a_start_enclosed_by_walls_says_so():
    text = "#####\n#...#\n#####\n#>#.#\n#####\n"
    with pytest.raises(MapError, match=r"start is enclosed by walls.*start at row 3, column 1"):
        room_from_map(text)


def test_rows_count_from_the_real_line_after_blank_lines():
    text = "\n\n#####\n#>..#\n#..x#\n#####\n"
    with pytest.raises(MapError, match=r"row 4, column 3"):
        room_from_map(text)
    with pytest.raises(MapError, match=r"cannot leave its start cell at row 4, column 1"):
        room_from_map("\n\n\n" + ONE_CELL)


def test_flood_fill_is_4_connected():
    free = np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 0]], bool)
    reached = roomcheck.reachable(free, (2, 2))
    assert reached.sum() == 2 and not reached[1, 1]


def test_a_hand_built_room_is_checked_when_loaded():
    room = room_from_map(TWO_CELLS)
    # Only the start cell is free: the other one turned to wall.
    walled = dataclasses.replace(
        room, free=room.free & (np.arange(4) != 2), wall_adjacent=room.wall_adjacent & (np.arange(4) != 2)
    )
    with pytest.raises(MapError, match="cannot leave its start cell at row 1, column 1"):
        load_rooms([walled])
    # A start off the cell centre, 0.1 m from the west wall: the disc does not fit.
    off = dataclasses.replace(room, start=np.array([1.1, 1.5, 0.0]))
    with pytest.raises(MapError, match=r"disc \(radius 0.3 m\) does not fit at the start at row 1, column 1"):
        load_rooms([off])
    inside_wall = dataclasses.replace(room, start=np.array([0.5, 1.5, 0.0]))
    with pytest.raises(MapError, match="row 1, column 0 is in a wall cell"):
        load_rooms([inside_wall])
    outside = dataclasses.replace(room, start=np.array([9.0, 1.5, 0.0]))
    with pytest.raises(MapError, match="outside the map"):
        load_rooms([outside])


def test_clearance_is_the_distance_to_the_nearest_wall_cell():
    free = room_from_map(TWO_CELLS).free
    assert roomcheck._clearance(free, 1.5, 1.5) == pytest.approx(0.5)
    assert roomcheck._clearance(free, 1.2, 1.5) == pytest.approx(0.2)


@pytest.mark.parametrize(
    "rows, cols, fragment",
    [
        (10000, 3, "at most 1024 cells a side"),
        (3, 2000, "at most 1024 cells a side"),
        (300, 300, "at most 65536 cells"),
    ],
)
def test_maps_beyond_the_limits_are_refused_before_parsing(rows, cols, fragment):
    lines = ["#" * cols] + ["#" + "." * (cols - 2) + "#"] * (rows - 2) + ["#" * cols]
    lines[1] = "#>" + lines[1][2:]
    with pytest.raises(MapError, match=fragment) as e:
        room_from_map("\n".join(lines))
    assert f"{rows} rows x {cols} columns" in str(e.value)


def test_map_paths_that_are_not_regular_files(tmp_path):
    fifo = tmp_path / "fifo.txt"
    os.mkfifo(fifo)
    (tmp_path / "a.txt").symlink_to(tmp_path / "b.txt")
    (tmp_path / "b.txt").symlink_to(tmp_path / "a.txt")
    (tmp_path / "broken.txt").symlink_to(tmp_path / "nowhere.txt")
    big = tmp_path / "big.txt"
    big.write_bytes(b"#" * (roomcheck.MAX_MAP_BYTES + 1))
    cases = [
        (fifo, "is a FIFO"),
        ("/dev/zero", "is a character device"),
        (tmp_path / "a.txt", "symbolic link loop"),
        (tmp_path / "broken.txt", "broken symbolic link"),
        (big, "bytes"),
        (tmp_path, "is a folder"),
        (tmp_path / "missing.txt", "no such file"),
    ]
    for path, fragment in cases:
        with pytest.raises(MapError, match=fragment):
            load_room(str(path))


def test_a_folder_reports_its_bad_map_by_name(tmp_path):
    (tmp_path / "a.txt").write_text(TWO_CELLS)
    (tmp_path / "b.txt").write_text(ONE_CELL)
    with pytest.raises(MapError, match=r"b\.txt: room 'b': the robot cannot leave"):
        load_rooms(str(tmp_path))
    (tmp_path / "b.txt").unlink()
    os.mkfifo(tmp_path / "c.txt")
    with pytest.raises(MapError, match=r"c\.txt.*is a FIFO"):
        load_rooms(str(tmp_path))


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("generated:99999999999999999999", f"seeds are 0 to {MAX_SEED}"),
        (f"generated:{MAX_SEED + 1}", f"seeds are 0 to {MAX_SEED}"),
        ("generated:0-99999999999", "out of range"),
        ("generated:0-4000000000", "more than 10000"),
        ("generated:0-20000", "more than 10000"),
        ("generated:03", "leading zeros"),
        ("generated:+3", "decimal digits"),
        ("generated:\u0663", "decimal digits"),
        ("generated:1_0", "decimal digits"),
        ("generated:5-2", "runs backwards"),
        ("generated:1-2-3", "generated:A-B"),
    ],
)
def test_generated_seeds_out_of_range_or_not_canonical(spec, fragment):
    with pytest.raises(MapError, match=fragment):
        parse_generated(spec)


def test_generated_seeds_at_the_limits_are_accepted():
    assert parse_generated(f"generated:0,{MAX_SEED}") == [0, MAX_SEED]
    assert parse_generated("generated:4-6, 9") == [4, 5, 6, 9]


def test_selectors_of_the_wrong_type_and_nul_in_a_path():
    for spec, fragment in (
        (5, "sequence"),
        (None, "sequence"),
        (b"env1", "sequence"),
        ([5], "got 5"),
        (["a\0b"], "NUL"),
    ):
        with pytest.raises(MapError, match=fragment):
            load_rooms(spec)


def test_a_byte_order_mark_is_not_a_map_character(tmp_path):
    path = tmp_path / "bom.txt"
    path.write_bytes(b"\xef\xbb\xbf" + TWO_CELLS.encode())
    assert load_room(str(path)).max_fitness == 2
