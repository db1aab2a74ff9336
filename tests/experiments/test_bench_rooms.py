"""The rooms axis of ``gepjax bench --scaling`` run alone
(``python -m gepjax.experiments.bench_rooms``): merged into an existing
scaling JSON, the other axes kept."""

import json

from gepjax.experiments import bench_rooms


def test_rooms_axis_merges_into_the_scaling_json(tmp_path, monkeypatch, capsys):
    path = tmp_path / "scaling.json"
    path.write_text(json.dumps({"steps": 200, "batch": [{"robots": 1}]}))
    monkeypatch.setattr(bench_rooms, "SMOKE_ROOMS", ("generated:93",))
    assert bench_rooms.main(["--json", str(path), "--smoke"]) == 0
    data = json.loads(path.read_text())
    assert data["steps"] == 200 and data["batch"] == [{"robots": 1}]
    (room,) = data["room_complexity"]["rooms"]
    assert room["room"] == "generated:93" and room["grid"] == [21, 21] and room["segments"] == 12
    assert room["wall_slots"] == 6 and room["auto"] == "brute"
    for p in ("brute", "culled"):
        assert room[p]["robot_steps_per_s"] > 0 and room[p]["ns_per_robot_step"] > 0
    assert "generated:93" in capsys.readouterr().out
