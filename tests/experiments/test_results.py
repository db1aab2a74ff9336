"""Results container: success predicate (Table I) on a hand-made history,
the results folder's files and columns, save/load round trip, concat."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from gepjax.experiments.config import Config
from gepjax.experiments.results import HISTORY_COLUMNS, SweepResult, success_from_history


def _result(V=3, R=2, N=4, G=6, seed=0, **kw):
    rng = np.random.default_rng(seed)
    best = np.maximum.accumulate(rng.integers(-20, 80, (V, R, N, G)).astype(np.float32), axis=-1)
    mean = rng.normal(-500, 300, (V, R, N, G)).astype(np.float32)
    karva = [[[f"D{v}{r}{n}FL | TQ" for n in range(N)] for r in range(R)] for v in range(V)]
    expr = [[[f"left = D[ramp](0.5*F - 1.0)\nright = {v}{r}{n}" for n in range(N)] for r in range(R)] for v in range(V)]
    rooms = ["env1", "env2", "env3"][:R]
    return SweepResult.from_history(
        [f"var-{v}" for v in range(V)],
        rooms,
        best,
        mean,
        [72.0, 76.0, 50.0][:R],
        best_karva=karva,
        best_expression=expr,
        config_toml=Config().to_toml(),
        meta={"wall_time_s": 12.5, "machine": "test box", "devices": ["cpu:0"], "bad": float("nan"), **kw},
    )


def test_success_against_hand_made_history():
    # V=2 variants, R=2 rooms (maxima 72, 76), 3 runs, 5 generations.
    best = np.array(
        [
            [  # variant 0
                [[10, 40, 72, 72, 72], [10, 20, 30, 40, 71], [72, 72, 72, 72, 72]],  # env1
                [[10, 40, 72, 75, 76], [76, 76, 76, 76, 76], [0, 0, 0, 0, 0]],  # env2
            ],
            [  # variant 1: no elitism, success at a middle generation still counts
                [[0, 72, 5, 5, 5], [np.nan] * 5, [71.9999999, 0, 0, 0, 0]],
                [[0, 0, 0, 0, 80], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]],
            ],
        ],
        dtype=np.float64,
    )
    success, first = success_from_history(best, np.array([72.0, 76.0]))
    assert success.tolist() == [[[True, False, True], [True, True, False]], [[True, False, True], [True, False, False]]]
    assert first.tolist() == [[[2, -1, 0], [4, 0, -1]], [[1, -1, 0], [4, -1, -1]]]
    res = SweepResult.from_history(["a", "b"], ["env1", "env2"], best, best, [72, 76])
    np.testing.assert_allclose(res.success_rates(), [[2 / 3, 2 / 3], [2 / 3, 1 / 3]])
    md = res.success_table()
    assert md.splitlines()[0] == "| room | a | b |"
    assert md.splitlines()[2] == "| env1 | 66.7 | 66.7 |" and md.splitlines()[3] == "| env2 | 66.7 | 33.3 |"
    assert res.success_table("csv").splitlines() == ["room,a,b", "env1,66.7,66.7", "env2,66.7,33.3"]


def test_save_writes_every_file_with_exact_columns(tmp_path):
    res = _result()
    written = res.save(tmp_path)
    names = {p.name for p in written}
    assert names == {
        "config.toml",
        "history.csv",
        "summary.json",
        "success.md",
        "success.csv",
        "best_chromosomes.md",
        "best_chromosomes.json",
        "run.json",
        "manifest.json",
    }
    with open(tmp_path / "history.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == HISTORY_COLUMNS == ("variant", "room", "run", "generation", "best_fitness", "mean_fitness")
    assert len(rows) - 1 == 3 * 2 * 4 * 6
    assert rows[1][:4] == ["var-0", "env1", "0", "0"] and rows[2][:4] == ["var-0", "env1", "0", "1"]
    assert rows[-1][:4] == ["var-2", "env2", "3", "5"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["variants"] == res.variants and summary["rooms"] == ["env1", "env2"]
    assert summary["max_fitness"] == {"env1": 72.0, "env2": 76.0}
    cell = summary["results"]["var-1"]["env2"]
    fb = res.best_fitness[1, 1, :, -1]
    assert cell["success_rate"] == pytest.approx(res.success[1, 1].mean())
    assert cell["final_best_mean"] == pytest.approx(fb.mean())
    assert cell["final_best_std"] == pytest.approx(fb.std(ddof=1))
    assert cell["first_success"] == res.first_success[1, 1].tolist()
    assert "meta" not in summary  # the run's facts live in run.json: summary.json depends on the config alone
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["bad"] is None and meta["machine"] == "test box"
    chrom = json.loads((tmp_path / "best_chromosomes.json").read_text())
    assert len(chrom["runs"]) == 3 * 2 * 4 and chrom["runs"][0]["karva"] == "D000FL | TQ"
    assert "D000FL | TQ" in (tmp_path / "best_chromosomes.md").read_text()
    assert (tmp_path / "config.toml").read_text() == Config().to_toml()


def test_save_load_round_trip(tmp_path):
    res = _result(seed=3)
    res.save(tmp_path)
    back = SweepResult.load(tmp_path)
    assert back.variants == res.variants and back.rooms == res.rooms
    for name in ("best_fitness", "mean_fitness", "max_fitness", "success", "first_success"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name), err_msg=name)
    assert back.best_fitness.dtype == np.float64
    assert back.best_karva == res.best_karva and back.best_expression == res.best_expression
    assert back.config_toml == res.config_toml
    assert back.meta["wall_time_s"] == 12.5 and back.meta["devices"] == ["cpu:0"]


def test_history_csv_is_what_a_csv_writer_writes_row_by_row():
    # The reference: one csv.writer row per (variant, room, run, generation),
    # labels that need quoting (a comma, a quote, a line break) included.
    res = _result(V=2, R=2, N=3, G=4, seed=5)
    res.variants, res.rooms = ["a,b", 'say "x"'], ["env1", "r\nx"]
    res.best_fitness[0, 0, 0, 0], res.mean_fitness[1, 1, 2, 3] = np.nan, -np.inf
    ref = io.StringIO()
    w = csv.writer(ref, lineterminator="\n")
    w.writerow(HISTORY_COLUMNS)
    for v, r, n, g in np.ndindex(res.best_fitness.shape):
        w.writerow(
            (
                res.variants[v],
                res.rooms[r],
                n,
                g,
                repr(float(res.best_fitness[v, r, n, g])),
                repr(float(res.mean_fitness[v, r, n, g])),
            )
        )
    assert res.history_csv() == ref.getvalue()


def test_toy_task_one_room_and_single_run(tmp_path):
    best = np.array([[[[1, 2, 4, 4]]]], float)  # V=1, R=1 ("xor"), 1 run, 4 generations
    res = SweepResult.from_history(["xor"], ["xor"], best, best / 2, [4])
    assert res.success.tolist() == [[[True]]] and res.first_success.tolist() == [[[2]]]
    res.save(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["results"]["xor"]["xor"]["final_best_std"] is None  # one run: no sample std
    back = SweepResult.load(tmp_path)
    assert back.best_karva == [[[""]]] and back.success.tolist() == [[[True]]]


def test_shape_checks():
    best = np.zeros((2, 2, 3, 4))
    with pytest.raises(ValueError, match="best_fitness"):
        SweepResult.from_history(["a"], ["env1", "env2"], best, best, [72, 76])
    with pytest.raises(ValueError, match="max_fitness"):
        SweepResult.from_history(["a", "b"], ["env1", "env2"], best, best, [72])
    with pytest.raises(ValueError, match="mean_fitness"):
        SweepResult.from_history(["a", "b"], ["env1", "env2"], best, best[..., :2], [72, 76])
    with pytest.raises(ValueError, match="unique"):
        SweepResult.from_history(["a", "a"], ["env1", "env2"], best, best, [72, 76])
    with pytest.raises(ValueError, match="best_karva"):
        SweepResult.from_history(["a", "b"], ["env1", "env2"], best, best, [72, 76], best_karva=[["x"]])


def test_concat_and_reorder():
    a, b = _result(V=2, seed=1), _result(V=1, seed=2)
    b.variants = ["mogep"]
    whole = SweepResult.concat([a, b], order=["var-1", "mogep", "var-0"])
    assert whole.variants == ["var-1", "mogep", "var-0"]
    np.testing.assert_array_equal(whole.best_fitness[1], b.best_fitness[0])
    np.testing.assert_array_equal(whole.success[2], a.success[0])
    assert whole.best_karva[0] == a.best_karva[1]
    with pytest.raises(ValueError, match="permutation"):
        SweepResult.concat([a, b], order=["var-1"])
    with pytest.raises(ValueError, match="rooms"):
        SweepResult.concat([a, _result(V=1, R=1)])
