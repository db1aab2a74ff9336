"""Checkpoints: every variant of configs/quick.toml (GEP-NN and moGEP, whose
genes carry zero-size weight arrays) checkpoints and resumes bit-exactly; a
damaged newest checkpoint falls back to the older one with one warning;
fewer generations resume from a kept checkpoint or are refused in one line;
a checkpoint of another config, code or random stream is refused before
anything compiles, naming the field."""

from __future__ import annotations

import pathlib
import shutil
import warnings

import numpy as np
import pytest

import gepjax
from gepjax.experiments import checkpoint as ckpt
from gepjax.experiments import sweep as sweeps
from gepjax.experiments.config import ConfigError

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHORT = ["runs=1", "generations=4", "chunk=2", "checkpoint_every=2", "population=6", "seconds=1.0"]


@pytest.fixture(scope="module")
def cfg():
    return sweeps.resolve(ROOT / "configs" / "quick.toml", SHORT)


@pytest.fixture(scope="module")
def full(cfg):
    """The uninterrupted run: the truth every resumed run must equal."""
    return sweeps.sweep(cfg, progress=False)


@pytest.fixture(scope="module")
def resumed(cfg, tmp_path_factory):
    """Two generations, then the same command with four on the same folder."""
    out = tmp_path_factory.mktemp("resume") / "res"
    first = sweeps.sweep(cfg.replace(generations=2), out=out, progress=False)
    second = sweeps.sweep(cfg, out=out, progress=False)
    return out, first, second


def _same(a, b, generations=None):
    g = slice(None) if generations is None else slice(0, generations)
    np.testing.assert_array_equal(a.best_fitness, b.best_fitness[..., g])
    np.testing.assert_array_equal(a.mean_fitness, b.mean_fitness[..., g])
    if generations is None:
        assert a.best_karva == b.best_karva and a.best_expression == b.best_expression
        for label in a.best_arrays:
            for k in ("genes", "weights"):
                np.testing.assert_array_equal(a.best_arrays[label][k], b.best_arrays[label][k])


def _copy_checkpoints(resumed, tmp_path) -> pathlib.Path:
    dst = tmp_path / "ck"
    shutil.copytree(resumed[0] / "checkpoints", dst)
    return dst


def test_every_quick_variant_checkpoints_and_resumes_bit_exactly(cfg, full, resumed):
    out, first, second = resumed
    assert "mogep" in full.variants and full.meta["programs"] == 2, "GEP-NN and moGEP: two programs"
    assert first.meta["resumed_from"] == [0, 0]
    assert second.meta["resumed_from"] == [2, 2], "the rerun must start from the checkpoints"
    _same(first, full, generations=2)
    _same(second, full)
    for group in ("group0", "group1"):
        assert ckpt.GroupCheckpoints(out / "checkpoints" / group).steps() == [2, 4]
    assert not (out / ".lock").exists()


def test_damaged_newest_checkpoint_falls_back_with_one_warning(cfg, full, resumed, tmp_path):
    ck = _copy_checkpoints(resumed, tmp_path)
    newest = ck / "group0" / "4"
    largest = max((p for p in newest.rglob("*") if p.is_file()), key=lambda p: p.stat().st_size)
    largest.write_bytes(largest.read_bytes()[: largest.stat().st_size // 2])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = sweeps.sweep(cfg, checkpoint_dir=ck, progress=False)
    msgs = [str(w.message) for w in caught if "damaged" in str(w.message)]
    assert len(msgs) == 1 and "\n" not in msgs[0] and "group0" in msgs[0], msgs
    assert res.meta["resumed_from"] == [2, 4]
    _same(res, full)


def test_crash_after_first_checkpoint_resumes(cfg, full, tmp_path, monkeypatch):
    real_save = ckpt.GroupCheckpoints.save
    calls = []

    def crashing_save(self, step, arrays, fp):
        if calls:
            raise KeyboardInterrupt  # Ctrl-C right after the first checkpoint
        calls.append(step)
        return real_save(self, step, arrays, fp)

    monkeypatch.setattr(ckpt.GroupCheckpoints, "save", crashing_save)
    out = tmp_path / "res"
    with pytest.raises(KeyboardInterrupt):
        sweeps.sweep(cfg, out=out, progress=False)
    monkeypatch.setattr(ckpt.GroupCheckpoints, "save", real_save)
    assert not (out / ".lock").exists(), "the lock goes with the interrupted sweep"
    assert not (out / "summary.json").exists()
    res = sweeps.sweep(cfg, out=out, progress=False)
    assert res.meta["resumed_from"] == [2, 0]
    _same(res, full)


def test_fewer_generations_resume_from_a_kept_checkpoint_or_are_refused(cfg, full, resumed, tmp_path):
    ck = _copy_checkpoints(resumed, tmp_path)
    short = sweeps.sweep(cfg.replace(generations=2), checkpoint_dir=ck, progress=False)
    assert short.meta["resumed_from"] == [2, 2]
    _same(short, full, generations=2)
    for group in ("group0", "group1"):
        shutil.rmtree(ck / group / "2")
    with pytest.raises(ConfigError, match=r"at generation 4, past generations = 2; set generations >= 4") as e:
        sweeps.sweep(cfg.replace(generations=2), checkpoint_dir=ck, progress=False)
    assert e.value.key == "generations" and "\n" not in str(e.value)
    assert ckpt.GroupCheckpoints(ck / "group0").steps() == [4], "a refusal deletes nothing"


@pytest.fixture
def no_compile(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("compiled before refusing")

    monkeypatch.setattr(sweeps, "_programs", refuse)


@pytest.mark.parametrize("change, field", [
    ({"seed": 1}, "seed"),
    ({"one_point": 0.5}, "one_point"),
    ({"runs": 2}, "runs"),
    ({"population": 8}, "population"),
])
def test_other_config_is_refused_before_compiling(cfg, resumed, tmp_path, no_compile, change, field):
    ck = _copy_checkpoints(resumed, tmp_path)
    with pytest.raises(ConfigError, match="holds another config") as e:
        sweeps.sweep(cfg.replace(**change), checkpoint_dir=ck, progress=False)
    assert e.value.key == field and "\n" not in str(e.value), str(e.value)
    assert "overwrite=True" in str(e.value)


def test_other_code_or_stream_is_refused(cfg, resumed, tmp_path, no_compile, monkeypatch):
    ck = _copy_checkpoints(resumed, tmp_path)
    monkeypatch.setattr(ckpt, "STREAM_VERSION", ckpt.STREAM_VERSION + 1)
    with pytest.raises(ConfigError, match=f"random-stream version {ckpt.STREAM_VERSION - 1}, this is"):
        sweeps.sweep(cfg, checkpoint_dir=ck, progress=False)
    monkeypatch.setattr(ckpt, "STREAM_VERSION", ckpt.STREAM_VERSION - 1)
    monkeypatch.setattr(gepjax, "__version__", "99.0")
    with pytest.raises(ConfigError, match="gepjax version .*, this is 99.0"):
        sweeps.sweep(cfg, checkpoint_dir=ck, progress=False)


def test_long_sweep_without_checkpoints_warns_once(cfg, full, monkeypatch):
    monkeypatch.setattr(sweeps, "LONG_SWEEP_S", 0.0)
    for every, expected in ((0, 1), (2, 0)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sweeps.sweep(cfg.replace(generations=2, checkpoint_every=every), progress=False)
        msgs = [str(w.message) for w in caught if "checkpoint_every = 0" in str(w.message)]
        assert len(msgs) == expected, (every, msgs)
