"""``gepjax evaluate`` and :func:`gepjax.experiments.evaluate.evaluate`: any
controller in any room, from the map's start or random starts, one compile
for rooms of different sizes.

Truth: the fitness the sweep recorded (the same JAX simulator), and
``sims.wallfollow.reference`` (float64 NumPy, no shared code) for rooms and
starts the sweep never saw.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
from PIL import Image

from gepjax.errors import UserError
from gepjax.experiments import cli, export
from gepjax.experiments.evaluate import CSV_COLUMNS, evaluate, load_controllers
from gepjax.problems.wallfollow import controllers as robot
from sims.wallfollow import load_room, reference, room_from_map
from sims.wallfollow.schedule import sensor_schedule

from ._tiny import tiny_results

SMALL_MAP = """
##########
#........#
#..##....#
#........#
#>.......#
##########
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return tiny_results(tmp_path_factory)


@pytest.fixture(scope="module")
def ctrls(tiny):
    return load_controllers(tiny, all=True)


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    p = tmp_path_factory.mktemp("maps") / "small.txt"
    p.write_text(SMALL_MAP)
    return p


def _reference_fitness(ctrl, room, steps=None):
    sim = ctrl.simulator
    n = steps or sim["n_steps"]
    params = reference.ReferenceParams(
        dt=sim["dt"],
        radius=sim["radius"],
        wheel_distance=sim["wheel_distance"],
        sensor_range=sim["sensor_range"],
        collision_penalty=sim["collision_penalty"],
        wander_penalty=sim["wander_penalty"],
        stationary_penalty=sim["stationary_penalty"],
        max_wheel_speed=math.inf if sim["max_wheel_speed"] is None else sim["max_wheel_speed"],
    )
    mask = sensor_schedule(n, sim["dt"], sim["sensor_hz"], sim["sensor_schedule"])
    return reference.run(room, lambda r: ctrl(r), n, params, sensor_mask=mask, collision=sim["collision"]).fitness


ROOMS3 = ("env1", "env2")  # plus the small map: three rooms of three sizes


def test_map_start_reproduces_the_recorded_fitness_in_rooms_of_three_sizes(ctrls, small_map):
    """All four controllers in env1, env2 and a small map, one compile per
    genome layout: env1 gives the fitness the sweep recorded; the other rooms
    agree with the float64 reference."""
    assert len(ctrls) == 4 and [c.provenance["variant"] for c in ctrls] == ["gepnn-ramp"] * 2 + ["mogep"] * 2
    rooms = [*ROOMS3, str(small_map)]
    robot._batched.cache_clear()
    ev = evaluate(ctrls, rooms)
    for c in ctrls[1:3]:  # one program per layout, for 2 controllers x 3 rooms of 3 sizes
        assert robot._batched(c.spec(), 60, "swept", False, False)._cache_size() == 1
    recs = {(r["variant"], r["run"], r["test_room"]): r for r in ev.records}
    assert len(recs) == 4 * 3
    for c in ctrls:
        p = c.provenance
        assert recs[(p["variant"], p["run"], "env1")]["fitness"] == p["fitness"]
    assert all(r["start"] == "map" for r in ev.records)
    assert {r["wall_adjacent"] for r in ev.records if r["test_room"] == "env2"} == {76}
    small = room_from_map(SMALL_MAP, "small")
    assert {r["wall_adjacent"] for r in ev.records if r["test_room"] == str(small_map)} == {small.wall_adjacent_count}
    for c in (ctrls[0], ctrls[3]):
        p = c.provenance
        for name, room in (("env2", load_room("env2")), (str(small_map), small)):
            assert recs[(p["variant"], p["run"], name)]["fitness"] == _reference_fitness(c, room), (c.label, name)


def _random_eval(ctrl, small_map, **kw):
    return evaluate(ctrl, ["env2", str(small_map)], start="random", starts=2, steps=40, trajectories=True, **kw)


def test_random_starts_are_deterministic_wall_adjacent_and_extend(ctrls, small_map):
    room = load_room("env2")
    p5 = robot.start_poses(room, "random", 5, seed=3)
    assert np.array_equal(robot.start_poses(room, "random", 2, seed=3), p5[:2])
    assert not np.array_equal(robot.start_poses(room, "random", 2, seed=4), p5[:2])
    for x, y, t in p5:
        assert room.wall_adjacent[room.cell_of(x, y)] and -math.pi <= t < math.pi
        assert x % 1 == 0.5 and y % 1 == 0.5
    ev = _random_eval(ctrls[2], small_map, seed=3)
    again = _random_eval(ctrls[2], small_map, seed=3)
    assert [r["fitness"] for r in ev.records] == [r["fitness"] for r in again.records]
    assert [r["start"] for r in ev.records] == ["random:0", "random:1"] * 2
    assert np.array_equal(ev.rollouts.poses[0], p5[:2])
    # a random start against the float64 reference started at the same pose
    moved = dataclasses.replace(room, start=p5[1])
    assert ev.records[1]["fitness"] == _reference_fitness(ctrls[2], moved, 40)
    assert np.allclose(ev.rollouts.trajectory[0, 0, 1, 0], p5[1], atol=1e-6)


def test_errors_are_one_line(ctrls, tmp_path, capsys):
    with pytest.raises(UserError, match="room"):
        evaluate(ctrls[0], ["no-such-room"])
    with pytest.raises(UserError, match="starts"):
        evaluate(ctrls[0], ["env1"], start="map", starts=2)
    with pytest.raises(UserError, match="start"):
        evaluate(ctrls[0], ["env1"], start="anywhere")
    doc = export.example_document()
    doc["task"] = "xor"
    with pytest.raises(UserError, match="evaluate hook"):
        evaluate(export.Controller(doc), ["env1"])
    bad = tmp_path / "bad.txt"
    bad.write_text("#####\n#>..\n#####\n")
    f = tmp_path / "c.json"
    ctrls[0].save(f)
    assert cli.main(["evaluate", str(f), "--room", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ragged" in err
    assert cli.main(["evaluate", str(f), "--all"]) == 2
    assert cli.main(["evaluate", str(f), "--starts", "3"]) == 2


def test_cli_evaluate_a_json_export_prints_and_draws(ctrls, small_map, tmp_path, capsys):
    f = tmp_path / "c.json"
    ctrls[2].save(f)
    out = tmp_path / "eval"
    assert (
        cli.main(
            [
                "evaluate",
                str(f),
                "--room",
                "env2",
                str(small_map),
                "--steps",
                "40",
                "--start",
                "random",
                "--starts",
                "2",
                "--seed",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    lines = capsys.readouterr().out.splitlines()
    text = [line for line in lines if "fitness" in line]
    assert (
        len(text) == 4 and "covered" in text[0] and "of 76 wall-adjacent cells" in text[0] and "collisions" in text[0]
    )
    pngs, gifs = sorted(out.glob("*.png")), sorted(out.glob("*.gif"))
    assert len(pngs) == 2 and len(gifs) == 2
    with Image.open(gifs[0]) as im:  # frames at steps 0, 10, 20, 30, 40 (identical ones merged)
        assert im.format == "GIF" and 1 <= im.n_frames <= 5
    with Image.open(pngs[0]) as im:
        assert im.size[0] > 300


def test_cli_evaluate_all_writes_generalisation_csv_and_heatmap(tiny, small_map, tmp_path, capsys):
    out = tmp_path / "gen"
    assert cli.main(["evaluate", str(tiny), "--all", "--room", *ROOMS3, str(small_map), "--out", str(out)]) == 0
    with open(out / "generalisation.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == 4 * 3  # controllers x rooms x one start
    for r in rows:
        assert float(r["normalised_fitness"]) == pytest.approx(float(r["fitness"]) / float(r["max_fitness"]))
        assert r["train_rooms"] == "env1" and r["start"] == "map"
    assert [r["test_room"] for r in rows[:3]] == [*ROOMS3, str(small_map)]
    assert {r["wall_adjacent"] for r in rows if r["test_room"] == "env1"} == {"72"}
    with Image.open(out / "generalisation.png") as im:
        assert im.size[0] > 200
    assert "share of rollouts reaching the test room's maximum" in capsys.readouterr().out


def test_exported_json_and_results_folder_give_the_same_controller(tiny, small_map, tmp_path):
    assert cli.main(["export", str(tiny), "--variant", "mogep", "--run", "0", "-o", str(tmp_path / "m.json")]) == 0
    a = _random_eval(str(tmp_path / "m.json"), small_map).records
    b = _random_eval(load_controllers(tiny, variant="mogep", run=0), small_map).records
    assert a == b
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["provenance"]["variant"] == "mogep" and doc["provenance"]["run"] == 0


def test_pictures_are_named_after_the_map_stem_and_never_overwritten(tmp_path, capsys):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "my-room.txt").write_text(SMALL_MAP)
    f = tmp_path / "c.json"
    export.write(export.example_document(), f)
    out = tmp_path / "eval"
    a, b = str(tmp_path / "a" / "my-room.txt"), str(tmp_path / "b" / "my-room.txt")
    base = ["evaluate", str(f), "--steps", "5", "--no-gif", "--out", str(out)]
    assert cli.main(base + ["--room", a]) == 0
    assert [p.name for p in out.iterdir()] == ["trajectory_example_env1_run0_my-room.png"]
    first = (out / "trajectory_example_env1_run0_my-room.png").read_bytes()
    capsys.readouterr()
    assert cli.main(base + ["--room", a, "env1"]) == 2  # refused before anything is evaluated or drawn
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "my-room.png: exists" in err[0] and "--overwrite" in err[0] and "--out" in err[0]
    assert [p.name for p in out.iterdir()] == ["trajectory_example_env1_run0_my-room.png"]
    assert (out / "trajectory_example_env1_run0_my-room.png").read_bytes() == first
    assert cli.main(base + ["--room", a, b, "--overwrite"]) == 0  # two maps of one stem keep a short hash each
    names = sorted(p.name for p in out.iterdir() if p.name != "trajectory_example_env1_run0_my-room.png")
    assert len(names) == 2 and all(len(n) == len("trajectory_example_env1_run0_my-room_123456.png") for n in names)


def test_picture_stems_stay_under_the_file_name_limit():
    stems = robot.picture_stems("x" * 300, ["maps/" + "r" * 300 + ".txt", "env1"])
    assert all(len(s.encode()) <= robot.MAX_STEM_BYTES for s in stems) and stems[0] != stems[1]
    assert robot.picture_stems("c", ["generated:3", "env1", "room.txt"]) == [
        "trajectory_c_generated_3",
        "trajectory_c_env1",
        "trajectory_c_room",
    ]
