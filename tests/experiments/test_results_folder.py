"""The results folder loses nothing: a bad --out is refused before anything
compiles; a room given as a map file path gets a safe file name; two runs of
the same command write byte-identical results (run facts go to run.json); a
folder of another config is never overwritten silently; a folder being
written is locked, a dead writer's lock is taken over."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import warnings

import numpy as np
import pytest

from gepjax.errors import UserError
from gepjax.experiments import sweep as sweeps
from gepjax.experiments.config import ConfigError
from gepjax.experiments.results import SweepResult

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAP = ROOT / "sims" / "wallfollow" / "maps" / "env1.txt"
SAME_BYTES = [
    "config.toml",
    "history.csv",
    "summary.json",
    "success.md",
    "success.csv",
    "best_chromosomes.json",
    "best_chromosomes.md",
    "manifest.json",
]


@pytest.fixture(scope="module")
def xor():
    return sweeps.resolve(ROOT / "configs" / "xor.toml", ["population=10", "runs=2", "generations=2", "chunk=2"])


@pytest.fixture(scope="module")
def map_cfg():
    return sweeps.resolve(
        ROOT / "configs" / "gepnn-ramp.toml",
        ["population=6", "runs=1", "generations=2", "chunk=2", "seconds=1.0", f"rooms=[{json.dumps(str(MAP))}]"],
    )


@pytest.fixture(scope="module")
def two_map_runs(map_cfg, tmp_path_factory):
    base = tmp_path_factory.mktemp("maps")
    return [(sweeps.sweep(map_cfg, out=base / name, progress=False), base / name) for name in ("a", "b")]


@pytest.fixture
def no_compile(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("compiled before refusing")

    monkeypatch.setattr(sweeps, "_programs", refuse)


def test_bad_out_is_refused_before_compiling(xor, tmp_path, no_compile):
    f = tmp_path / "results.txt"
    f.write_text("not a folder")
    with pytest.raises(UserError, match="results.txt is a file") as e:
        sweeps.sweep(xor, out=f, progress=False)
    assert e.value.field == "out"
    with pytest.raises(UserError, match="lies under .*results.txt, which is a file"):
        sweeps.sweep(xor, out=f / "sub", progress=False)
    with pytest.raises(UserError, match="checkpoint_dir: .*results.txt is a file"):
        sweeps.sweep(xor.replace(checkpoint_every=1), checkpoint_dir=f, progress=False)
    with pytest.raises(UserError, match="devices: is empty"):
        sweeps.sweep(xor, devices=[], progress=False)
    assert f.read_text() == "not a folder"


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes read-only folders")
def test_read_only_out_is_refused_before_compiling(xor, tmp_path, no_compile):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(UserError, match="out: cannot write in the folder"):
            sweeps.sweep(xor, out=ro, progress=False)
    finally:
        ro.chmod(0o700)


def test_map_file_room_gets_a_safe_file_name(two_map_runs):
    res, out = two_map_runs[0]
    assert res.rooms == [str(MAP)]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(SAME_BYTES + ["run.json", "best_gepnn-ramp.npz"]), names
    back = SweepResult.load(out)
    assert back.rooms == [str(MAP)]
    np.testing.assert_array_equal(back.best_fitness, res.best_fitness)
    assert back.meta["resumed_from"] == [0]
    arrays = np.load(out / "best_gepnn-ramp.npz")
    np.testing.assert_array_equal(arrays["genes"], res.best_arrays["gepnn-ramp"]["genes"])


def test_labels_with_one_file_name_are_refused(xor, no_compile):
    cfg = xor.replace(variants=({"label": "a b", "seed": 1}, {"label": "a_b", "seed": 2}))
    with pytest.raises(ConfigError, match="'a b' and 'a_b' give the same file name"):
        sweeps.sweep(cfg, progress=False)


def test_two_identical_sweeps_write_identical_bytes(two_map_runs):
    (_, a), (_, b) = two_map_runs
    for name in SAME_BYTES + ["best_gepnn-ramp.npz"]:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    summary = json.loads((a / "summary.json").read_text())
    assert "meta" not in summary
    run = json.loads((a / "run.json").read_text())
    assert {"wall_s", "date", "machine", "devices", "processes", "compile_s", "resumed_from"} <= set(run)


def test_old_folder_with_meta_in_summary_loads(two_map_runs, tmp_path):
    _, src = two_map_runs[0]
    old = tmp_path / "old"
    shutil.copytree(src, old)
    summary = json.loads((old / "summary.json").read_text())
    summary["meta"] = json.loads((old / "run.json").read_text())
    (old / "summary.json").write_text(json.dumps(summary))
    (old / "run.json").unlink()
    (old / "manifest.json").unlink()  # older than the manifest too
    with pytest.warns(UserWarning, match="has no manifest.json"):
        back = SweepResult.load(old)
    assert back.meta["machine"] == summary["meta"]["machine"] and back.meta["resumed_from"] == [0]


def test_folder_of_another_config_is_not_overwritten_silently(xor, tmp_path):
    out = tmp_path / "res"
    sweeps.sweep(xor, out=out, progress=False)
    before = (out / "history.csv").read_bytes()
    with pytest.raises(UserError, match=r"holds results of another config \(seed = 0, not 1\).*overwrite=True") as e:
        sweeps.sweep(xor.replace(seed=1), out=out, progress=False)
    assert e.value.field == "out" and "\n" not in str(e.value)
    with pytest.raises(UserError, match="holds 2 generations of this config, more than generations = 1"):
        sweeps.sweep(xor.replace(generations=1), out=out, progress=False)
    assert (out / "history.csv").read_bytes() == before
    sweeps.sweep(xor, out=out, progress=False)  # the same command again: allowed, same bytes
    assert (out / "history.csv").read_bytes() == before
    res = sweeps.sweep(xor.replace(seed=1), out=out, progress=False, overwrite=True)
    assert "seed = 1" in (out / "config.toml").read_text()
    np.testing.assert_array_equal(SweepResult.load(out).best_fitness, res.best_fitness)
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "no lock or temporary left"


def test_locked_folder_is_refused_and_a_dead_lock_taken_over(xor, tmp_path):
    out = tmp_path / "res"
    out.mkdir()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".lock").write_text(json.dumps({"host": socket.gethostname(), "pid": live.pid}))
        with pytest.raises(UserError, match=f"being written by another sweep \\(pid {live.pid}"):
            sweeps.sweep(xor, out=out, progress=False)
    finally:
        live.kill()
        live.wait()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sweeps.sweep(xor, out=out, progress=False)  # the sleeper is gone: its lock is stale
    assert [str(w.message) for w in caught if "stale lock" in str(w.message)]
    assert (out / "summary.json").is_file() and not (out / ".lock").exists()
