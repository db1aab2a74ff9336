"""Faults while writing and reading results folders: a full disk during a
save keeps the old results whole, an interrupted swap is refused, the
manifest is written last and checked, damaged locks are taken over, a full
disk or a closed pipe ends the command in one line (or quietly), and
SIGTERM does what Ctrl-C does.  In-process, but for SIGTERM and a closed
standard output, which need a process of their own."""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from gepjax.errors import UserError
from gepjax.experiments import cli, safeio
from gepjax.experiments.results import SweepResult, read_results
from gepjax.experiments.results.manifest import MANIFEST_NAME, add_manifest
from gepjax.experiments.results.manifest import main as manifest_main

ROOT = pathlib.Path(__file__).resolve().parents[2]
XOR = str(ROOT / "configs" / "xor.toml")


def _result(seed: int) -> SweepResult:
    rng = np.random.default_rng(seed)
    best = np.maximum.accumulate(rng.uniform(0, 4, (1, 1, 3, 4)), axis=-1)
    res = SweepResult.from_history(["a"], ["xor"], best, best - 1.0, [4.0], config_toml=f"seed = {seed}\n")
    res.best_arrays = {
        "a": {"genes": np.full((1, 3, 1, 7), seed, np.int32), "weights": np.zeros((1, 3, 1, 0), np.float32)}
    }
    return res


def _quiet_read(d):
    return read_results(d)


def _one_line(argv):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = cli.main(argv)
    return rc, [x for x in err.getvalue().splitlines() if x.strip()]


def test_full_disk_during_a_save_keeps_the_old_results_whole(tmp_path, monkeypatch):
    d = tmp_path / "out"
    _result(0).save(d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(safeio.os, "fsync", full)
    with pytest.raises(OSError) as e:
        _result(1).save(d)
    assert e.value.errno == errno.ENOSPC and e.value.filename.startswith(str(d))  # the file is named
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before  # nothing half-replaced, no staging left
    np.testing.assert_array_equal(_quiet_read(d).best_fitness, _result(0).best_fitness)


def test_a_swap_interrupted_midway_is_refused_and_the_next_save_repairs_it(tmp_path, monkeypatch):
    d = tmp_path / "out"
    _result(0).save(d)
    real, calls = os.replace, []

    def crash(a, b):
        calls.append(b)
        if len(calls) == 3:
            raise KeyboardInterrupt  # a kill between two moves
        real(a, b)

    monkeypatch.setattr(safeio.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        _result(1).save(d)
    monkeypatch.undo()
    with pytest.raises(UserError, match=r"\.swapping: a save into this folder stopped"):
        read_results(d)
    (d / safeio.SWAP_NAME).rename(tmp_path / "moved")  # even without the marker, the manifest catches the mix
    with pytest.raises(UserError, match="does not belong to this results folder"):
        read_results(d)
    _result(1).save(d)
    np.testing.assert_array_equal(read_results(d).best_fitness, _result(1).best_fitness)
    assert sorted(p.name for p in d.iterdir() if p.name.startswith(".")) == []


def test_a_folder_without_manifest_warns_once_and_gets_one_from_the_documented_command(tmp_path, capsys):
    d = tmp_path / "old"
    _result(0).save(d)
    (d / MANIFEST_NAME).unlink()
    with pytest.warns(UserWarning, match="has no manifest.json") as w:
        read_results(d)
    assert len(w) == 1
    assert manifest_main([str(d)]) == 0 and (d / MANIFEST_NAME).exists()
    assert manifest_main([str(d)]) == 2 and "exists already" in capsys.readouterr().err
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_results(d)
    (d / "summary.json").write_text((d / "summary.json").read_text().replace('"runs": 3', '"runs": 3 '))
    with pytest.raises(UserError, match="summary.json: does not belong"):
        read_results(d)


def test_add_manifest_refuses_a_damaged_folder(tmp_path):
    d = tmp_path / "old"
    _result(0).save(d)
    (d / MANIFEST_NAME).unlink()
    (d / "history.csv").write_text("variant\n")
    with pytest.raises(UserError, match="history.csv"):
        add_manifest(d)
    assert not (d / MANIFEST_NAME).exists()


@pytest.mark.parametrize("content", [b'{"host": "%s", "pid": 99999999999999999999}', b"\xff\xfe not utf-8", b""])
def test_a_damaged_or_impossible_lock_is_taken_over_naming_the_file(tmp_path, content):
    lock = tmp_path / safeio.LOCK_NAME
    content = content.replace(b"%s", socket.gethostname().encode())
    lock.write_bytes(content)
    old = time.time() - 60
    os.utime(lock, (old, old))  # an empty lock younger than 10 s is one being written
    with pytest.warns(UserWarning, match=str(lock)):
        with safeio.FolderLock(tmp_path):
            assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()
    lock.write_bytes(content)
    os.utime(lock, (old, old))
    assert safeio.read_lock(tmp_path).live is False


def test_a_full_disk_for_the_lock_leaves_no_empty_lock(tmp_path, monkeypatch):
    real = os.fdopen

    class Full:
        def __init__(self, fd, mode):
            self.fh = real(fd, mode)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(safeio.os, "fdopen", Full)
    with pytest.raises(UserError, match="cannot write the lock .*No space left"):
        safeio.FolderLock(tmp_path).acquire()
    assert not (tmp_path / safeio.LOCK_NAME).exists()


def test_a_full_disk_and_a_full_stdout_end_in_one_line(tmp_path, monkeypatch):
    from gepjax.experiments import report

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out" / "fitness_best.png"))

    d = tmp_path / "out"
    _result(0).save(d)
    monkeypatch.setattr(report, "report", full)
    rc, lines = _one_line(["report", str(d)])
    assert rc == 2 and len(lines) == 1 and "fitness_best.png: No space left on device" in lines[0], lines
    rc, lines = _one_line(["report", str(d), "--debug"])  # the traceback, then the same line and status
    assert rc == 2 and lines[-1].startswith("gepjax: ") and any("Traceback" in x for x in lines)

    class FullStdout(io.StringIO):
        def flush(self):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(report, "report", lambda *a, **k: [d / "x.png"])
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(FullStdout()):
        rc = cli.main(["report", str(d)])
    assert rc == 2 and err.getvalue().strip() == (
        "gepjax: <standard output>: No space left on device (the disk is full: free some space or write elsewhere)"
    )


def test_changing_only_the_description_does_not_block_a_resume(tmp_path):
    from gepjax.experiments import checkpoint as ckpt
    from gepjax.experiments import sweep as sweeps

    cfg = sweeps.resolve(XOR, ["runs=2", "generations=2"])
    d = tmp_path / "out"
    d.mkdir()
    (d / "config.toml").write_text(cfg.to_toml())
    sweeps._check_results_folder(d, cfg.replace(description="another text"), overwrite=False)
    fp = ckpt.fingerprint([cfg], ["a"], 2, {})
    ckpt.check_fingerprint(fp, ckpt.fingerprint([cfg.replace(description="x")], ["a"], 2, {}), d)
    old = json.loads(json.dumps(fp))
    old["configs"][0]["description"] = "written before description was resumable"
    ckpt.check_fingerprint(old, fp, d)


def test_a_label_too_long_for_a_file_name_is_refused_before_anything_runs(tmp_path):
    from gepjax.experiments import sweep as sweeps
    from gepjax.experiments.config import ConfigError

    cfg = sweeps.resolve(XOR, []).replace(variants=({"label": "x" * 300},))
    with pytest.raises(ConfigError, match="file-name part of 300 bytes, over 64"):
        sweeps.validate(cfg.expand())


# --- a process of its own ------------------------------------------------------------

_HOLD = """
import sys, time
from gepjax.experiments import cli, safeio, sweep
def hold(cfg, out, **k):
    with safeio.FolderLock(out):
        print("ready", file=sys.stderr, flush=True)
        time.sleep(60)
sweep.sweep = hold
sys.exit(cli.main(["sweep", sys.argv[1], "--out", sys.argv[2], "--quiet"]))
"""


def test_sigterm_says_how_to_resume_releases_the_lock_and_exits_143(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-c", _HOLD, XOR, str(out)],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert p.stderr.readline().strip() == "ready"
        assert (out / safeio.LOCK_NAME).exists()
        p.send_signal(signal.SIGTERM)
        rc = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    err = p.stderr.read().strip().splitlines()
    assert rc == cli.EXIT_TERMINATED == 143
    assert len(err) == 1 and err[0].startswith("gepjax: terminated (SIGTERM); this sweep cannot be resumed"), err
    assert not (out / safeio.LOCK_NAME).exists()


def test_a_closed_stdout_ends_quietly_with_status_0():
    p = subprocess.Popen(
        [sys.executable, "-m", "gepjax.experiments.cli", "sweep", "--help"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()  # `gepjax ... | head` once head has exited
    rc = p.wait(timeout=120)
    assert rc == 0 and p.stderr.read() == b""
