"""Checkpoints: every variant of configs/quick.toml (GEP-NN and moGEP, whose
genes carry zero-size weight arrays) checkpoints and resumes bit-exactly; a
damaged newest checkpoint falls back to the older one with one warning;
fewer generations resume from a kept checkpoint or are refused in one line;
a checkpoint of another config, code or random stream is refused before
anything compiles, naming the field."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time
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


@pytest.mark.parametrize(
    "change, field",
    [
        ({"seed": 1}, "seed"),
        ({"one_point": 0.5}, "one_point"),
        ({"runs": 2}, "runs"),
        ({"population": 8}, "population"),
    ],
)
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


# A subprocess sweep that says when each save begins, so that the test can
# kill it at chosen moments into the save.
_KILLED_SWEEP = """
import sys
from gepjax.experiments import checkpoint as ckpt, sweep as sweeps
real = ckpt.GroupCheckpoints.save
def save(self, step, arrays, fp):
    print("save", step, flush=True)
    return real(self, step, arrays, fp)
ckpt.GroupCheckpoints.save = save
sweeps.sweep(sweeps.resolve(sys.argv[1], sys.argv[3:]), checkpoint_dir=sys.argv[2], progress=False)
print("done", flush=True)
"""
XOR_KILL = ["runs=2", "population=10", "generations=5", "chunk=1", "checkpoint_every=1"]


def test_sigkill_at_any_point_of_a_save_leaves_a_folder_that_resumes(tmp_path):
    """``kill -9`` of a sweep at several moments after its third save began
    (before, during and after orbax's rename of the step's temporary
    folder): every folder resumes, bit-exactly."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    delays = (0.003, 0.02, 0.1)
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                _KILLED_SWEEP,
                str(ROOT / "configs" / "xor.toml"),
                str(tmp_path / f"k{i}"),
                *XOR_KILL,
            ],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        for i in range(len(delays))
    ]
    for p, delay in zip(procs, delays):  # they run side by side; each is killed at its own moment
        for line in p.stdout:
            if line.strip() == "save 3":
                time.sleep(delay)
                p.send_signal(signal.SIGKILL)
                break
    for p in procs:
        p.wait(timeout=120)
        assert p.returncode == -signal.SIGKILL, "killed before its third save"
    cfg = sweeps.resolve(ROOT / "configs" / "xor.toml", XOR_KILL)
    full = sweeps.sweep(cfg, progress=False)
    starts = []
    for i in range(len(delays)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the killed sweep's stale lock is taken over with a warning
            res = sweeps.sweep(cfg, checkpoint_dir=tmp_path / f"k{i}", progress=False)
        starts.append(res.meta["resumed_from"][0])
        np.testing.assert_array_equal(res.best_fitness, full.best_fitness)
        np.testing.assert_array_equal(res.mean_fitness, full.mean_fitness)
        assert res.best_karva == full.best_karva
        assert not list((tmp_path / f"k{i}" / "group0").glob(f"*{ckpt.TMP_SUFFIX}*"))
    # Saves run in the background: when the third begins, the first is on disk, the second may not be.
    assert min(starts) >= 1, starts


def _arrays():
    return {
        "state/population/genes": np.arange(24, dtype=np.int32).reshape(2, 3, 4),
        "state/population/weights": np.zeros((2, 3, 0), np.float32),  # moGEP: no weight domain
        "state/key": np.arange(4, dtype=np.uint32).reshape(2, 2),
        "best": np.linspace(0, 1, 6).reshape(2, 3),
    }


def test_zero_size_arrays_live_in_the_metadata_and_come_back_empty(tmp_path):
    store = ckpt.GroupCheckpoints(tmp_path / "g")
    store.save(3, _arrays(), {"x": 1})
    store.close()
    meta = json.loads((tmp_path / "g" / "3" / "meta" / "metadata").read_text())  # plain JSON
    assert meta["arrays"]["state/population/weights"] == {"shape": [2, 3, 0], "dtype": "float32"}
    assert meta["fingerprint"] == {"x": 1} and meta["step"] == 3
    assert "weights" not in (tmp_path / "g" / "3" / "state" / "_METADATA").read_text(), "orbax holds no empty array"
    back = ckpt.GroupCheckpoints(tmp_path / "g").load(3)
    for name, a in _arrays().items():
        assert back.arrays[name].dtype == a.dtype and back.arrays[name].shape == a.shape, name
        np.testing.assert_array_equal(back.arrays[name], a)


def test_checkpoint_keep_is_max_to_keep_and_saves_can_run_in_the_background(tmp_path):
    for keep, async_save in ((1, False), (3, True)):
        store = ckpt.GroupCheckpoints(tmp_path / f"k{keep}", keep=keep, async_save=async_save)
        for step in (1, 2, 3, 4):
            arrays = _arrays()
            store.save(step, arrays, {})
            arrays["best"][:] = -1  # the caller reuses its buffers: the save holds its own copies
        store.close()
        assert store.steps() == [4, 3, 2, 1][:keep][::-1]
        np.testing.assert_array_equal(store.load(4).arrays["best"], _arrays()["best"])


def test_older_npz_checkpoints_are_refused_in_one_line(tmp_path):
    old = tmp_path / "g" / "2"
    old.mkdir(parents=True)
    np.savez(old / ckpt.NPZ_FILE, best=np.zeros(2))
    store = ckpt.GroupCheckpoints(tmp_path / "g")
    with pytest.raises(ConfigError, match=r"older \.npz format.*restart the sweep .* overwrite=True") as e:
        store.resume_point(4, {})
    assert e.value.key == "checkpoint_every" and "\n" not in str(e.value)
    assert (old / ckpt.NPZ_FILE).is_file(), "a refusal deletes nothing"
    assert store.resume_point(4, {}, overwrite=True) is None and store.steps() == []


def test_a_checkpoint_of_two_devices_resumes_on_one_and_on_two(tmp_path):
    """3 runs pad to 4 on two devices, not on one: the restore keeps the
    real runs and lays them out in the resuming program's sharding."""
    import jax

    cfg = sweeps.resolve(
        ROOT / "configs" / "xor.toml", ["runs=3", "population=10", "generations=4", "chunk=2", "checkpoint_every=2"]
    )
    one, two = jax.devices()[:1], jax.devices()[:2]
    full = sweeps.sweep(cfg, progress=False, devices=one)
    sweeps.sweep(cfg.replace(generations=2), checkpoint_dir=tmp_path / "two", progress=False, devices=two)
    shutil.copytree(tmp_path / "two", tmp_path / "copy")
    for where, devices in (("two", one), ("copy", two)):
        res = sweeps.sweep(cfg, checkpoint_dir=tmp_path / where, progress=False, devices=devices)
        assert res.meta["resumed_from"] == [2] and res.meta["device"].endswith(f"x{len(devices)}")
        _same(res, full)
    back = ckpt.GroupCheckpoints(tmp_path / "copy" / "group0").load(2)
    assert back.arrays["state/fitness"].shape[0] == 4, "saved as the two-device program held it, padding included"
