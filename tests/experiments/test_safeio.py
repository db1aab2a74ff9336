"""Atomic writes and the folder lock (no JAX): a failed write leaves the old
file whole and no temporary behind; the npz writer is byte-reproducible and
readable by numpy; a live lock refuses a second writer, a dead one is taken
over with one warning."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import warnings

import numpy as np
import pytest

from gepjax.errors import UserError
from gepjax.experiments import safeio


def _names(d):
    return sorted(p.name for p in d.iterdir())


def test_atomic_write_replaces_whole_file(tmp_path):
    p = tmp_path / "summary.json"
    safeio.atomic_write_text(p, "old\n")
    safeio.atomic_write_text(p, "new ü\n")
    assert p.read_bytes() == "new ü\n".encode()
    safeio.atomic_write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert _names(tmp_path) == ["summary.json"]


def test_failed_write_keeps_old_file_and_leaves_no_temporary(tmp_path):
    p = tmp_path / "history.csv"
    p.write_text("intact\n")

    class Boom(Exception):
        pass

    with pytest.raises(Boom):
        with safeio.atomic_path(p) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".csv" and tmp != p
            tmp.write_text("half of a fi")
            raise Boom
    assert p.read_text() == "intact\n"
    assert _names(tmp_path) == ["history.csv"]


def test_atomic_path_keeps_suffix_for_np_savez(tmp_path):
    p = tmp_path / "best_x.npz"
    with safeio.atomic_path(p) as tmp:
        np.savez(tmp, a=np.arange(4))  # np.savez would append .npz to another suffix
    assert np.load(p)["a"].tolist() == [0, 1, 2, 3]
    assert _names(tmp_path) == ["best_x.npz"]


def test_npz_is_byte_reproducible_and_loads(tmp_path):
    arrays = {"genes": np.arange(12, dtype=np.int32).reshape(2, 2, 3), "weights": np.zeros((2, 2, 0), np.float32)}
    a = safeio.atomic_save_npz(tmp_path / "a.npz", **arrays)
    b = safeio.atomic_save_npz(tmp_path / "b.npz", **arrays)
    assert a.read_bytes() == b.read_bytes()
    back = np.load(a)
    np.testing.assert_array_equal(back["genes"], arrays["genes"])
    assert back["weights"].shape == (2, 2, 0) and back["weights"].dtype == np.float32


def test_writable_folder_checks(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    with pytest.raises(UserError, match="a_file is a file") as e:
        safeio.check_writable_folder(f, "out")
    assert e.value.field == "out"
    with pytest.raises(UserError, match="lies under .*a_file, which is a file"):
        safeio.check_writable_folder(f / "sub" / "dir", "out")
    made = safeio.check_writable_folder(tmp_path / "new" / "deep")
    assert made.is_dir() and _names(made) == []


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes read-only folders")
def test_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(UserError, match="cannot write in the folder .*ro"):
            safeio.check_writable_folder(ro, "out")
        with pytest.raises(UserError, match="cannot create the folder"):
            safeio.check_writable_folder(ro / "sub", "out")
    finally:
        ro.chmod(0o700)


def test_lock_refuses_second_writer_and_is_removed_on_exception(tmp_path):
    with safeio.FolderLock(tmp_path) as lock:
        rec = json.loads(lock.path.read_text())
        assert rec["pid"] == os.getpid() and rec["host"] == socket.gethostname()
        with pytest.raises(UserError, match="being written by another sweep"):
            safeio.FolderLock(tmp_path).acquire()
    assert not (tmp_path / ".lock").exists()
    with pytest.raises(RuntimeError):
        with safeio.FolderLock(tmp_path):
            raise RuntimeError
    assert not (tmp_path / ".lock").exists()


def test_stale_lock_is_taken_over_with_one_warning(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a pid that ran on this host and is gone
    (tmp_path / ".lock").write_text(json.dumps({"host": socket.gethostname(), "pid": dead.pid}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with safeio.FolderLock(tmp_path) as lock:
            assert json.loads(lock.path.read_text())["pid"] == os.getpid()
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and "stale lock" in msgs[0] and str(dead.pid) in msgs[0] and "\n" not in msgs[0]


def test_lock_of_another_host_is_refused(tmp_path):
    (tmp_path / ".lock").write_text(json.dumps({"host": "elsewhere.invalid", "pid": 1}))
    with pytest.raises(UserError, match="host elsewhere.invalid.*delete that file"):
        safeio.FolderLock(tmp_path).acquire()
    assert (tmp_path / ".lock").exists(), "a lock that cannot be checked is left alone"
