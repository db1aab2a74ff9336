"""Writing files so that nothing is lost: atomic replacement and a folder lock.

Every results file is written under a temporary name in its own folder,
flushed to disk and then renamed over the target (``os.replace``, atomic on
POSIX and Windows), so a reader or a crash sees the old file or the new one,
never half of one.  A folder that a sweep is writing holds ``.lock`` (the
host and process id of the writer); a second writer is refused, and a lock
whose process is gone from this host is stale and taken over.

Examples:
    >>> import pathlib, tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> atomic_write_text(d / "a.txt", "hello\\n").read_text()
    'hello\\n'
    >>> with atomic_path(d / "b.txt") as tmp:
    ...     _ = tmp.write_text("via a temporary path")
    >>> sorted(p.name for p in d.iterdir())
    ['a.txt', 'b.txt']
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import secrets
import socket
import time
import warnings
import zipfile
from collections.abc import Iterator

import numpy as np

from gepjax.errors import UserError

LOCK_NAME = ".lock"
_TMP_TAG = ".tmp-"


def _tmp_name(path: pathlib.Path) -> pathlib.Path:
    """A fresh hidden name beside ``path`` that keeps its suffix (matplotlib
    and ``np.savez`` pick the format from it)."""
    return path.with_name(f".{path.stem}{_TMP_TAG}{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def _fsync_dir(folder: pathlib.Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # e.g. Windows: folders cannot be opened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[pathlib.Path]:
    """Write a file atomically through a temporary path.

    The body writes the temporary path (same folder, same suffix); on a
    normal exit it is flushed to disk and renamed over ``path``; on an
    exception it is removed and ``path`` is left as it was.

    Args:
        path: the file to (re)write.

    Returns:
        A context manager yielding the temporary :class:`pathlib.Path`.

    Examples:
        >>> import pathlib, tempfile, numpy as np
        >>> out = pathlib.Path(tempfile.mkdtemp()) / "x.npz"
        >>> with atomic_path(out) as tmp:
        ...     np.savez(tmp, a=np.arange(3))
        >>> np.load(out)["a"].tolist()
        [0, 1, 2]
    """
    path = pathlib.Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> pathlib.Path:
    """Replace ``path`` by ``data`` atomically (see :func:`atomic_path`).

    Args:
        path: the file to (re)write.
        data: its new content.

    Returns:
        ``path`` as a :class:`pathlib.Path`.
    """
    path = pathlib.Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> pathlib.Path:
    """Replace ``path`` by ``text`` atomically (see :func:`atomic_path`).

    Args:
        path: the file to (re)write.
        text: its new content (written with ``\\n`` line ends, as given).
        encoding: the text encoding.

    Returns:
        ``path`` as a :class:`pathlib.Path`.
    """
    return atomic_write_bytes(path, text.encode(encoding))


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of an uncompressed ``.npz`` of ``arrays`` that depend on the
    arrays alone (``np.savez`` stamps the current time into the zip), so two
    equal runs write byte-identical files.  ``np.load`` reads it.

    Args:
        arrays: name -> array (zero-size arrays are fine).

    Returns:
        The file content.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def atomic_save_npz(path: str | os.PathLike, **arrays) -> pathlib.Path:
    """``np.savez`` made atomic and byte-reproducible (see :func:`npz_bytes`).

    Args:
        path: the ``.npz`` file to (re)write.
        **arrays: name -> array.

    Returns:
        ``path`` as a :class:`pathlib.Path`.
    """
    return atomic_write_bytes(path, npz_bytes(arrays))


def check_writable_folder(path: str | os.PathLike, field: str = "out") -> pathlib.Path:
    """Make sure ``path`` is (or can be created as) a folder this process can
    write, before any work starts.  Creates it (and its parents).

    Args:
        path: the folder.
        field: what to name in the error (the argument or option it came from).

    Returns:
        The folder as a :class:`pathlib.Path`.

    Raises:
        UserError: naming ``path`` when it is a file, lies under a file, or
            cannot be created or written.
    """
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(field, f"{path} is a file, not a folder; choose a folder for the results")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UserError(field, f"{path} lies under {parent}, which is a file, not a folder")
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(field, f"cannot create the folder {path}: {e.strerror or e}") from None
    probe = path / f".write-test{_TMP_TAG}{os.getpid()}-{secrets.token_hex(4)}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise UserError(field, f"cannot write in the folder {path}: {e.strerror or e}") from None
    return path


# --------------------------------------------------------------------------
# The folder lock


def _pid_running(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return False
    return True


class FolderLock:
    """An exclusive lock on a folder: the file ``<folder>/.lock`` holding the
    JSON ``{"host", "pid", "since"}`` of its holder.

    Taking it fails with :class:`~gepjax.errors.UserError` while another
    live process holds it.  A lock left by a process that no longer runs on
    this host (a killed sweep) is stale: it is taken over with one warning,
    so the killed sweep can be resumed.  A lock from another host cannot be
    checked and is refused; the message says which file to delete.  Use it
    as a context manager (the lock is removed on exit, also on exceptions)
    or call :meth:`acquire` / :meth:`release`.

    Args:
        folder: the folder to lock (created if missing).
        field: what to name in the error (e.g. ``"out"``).

    Examples:
        >>> import tempfile
        >>> d = tempfile.mkdtemp()
        >>> with FolderLock(d) as lock:
        ...     lock.path.name
        '.lock'
    """

    def __init__(self, folder: str | os.PathLike, field: str = "out"):
        self.folder = pathlib.Path(folder)
        self.path = self.folder / LOCK_NAME
        self.field = field
        self._held = False

    def _record(self) -> bytes:
        return json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                           "since": time.strftime("%Y-%m-%d %H:%M:%S")}).encode()

    def acquire(self) -> "FolderLock":
        """Take the lock (see the class docstring).

        Returns:
            ``self``.

        Raises:
            UserError: when a live process (or another host) holds it.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._take_over_if_stale()
                continue
            except OSError as e:
                raise UserError(self.field, f"cannot create the lock {self.path}: {e.strerror or e}") from None
            with os.fdopen(fd, "wb") as fh:
                fh.write(self._record())
            self._held = True
            return self
        raise UserError(self.field, f"cannot take the lock {self.path}: another process keeps taking it")

    def _take_over_if_stale(self) -> None:
        try:
            text = self.path.read_text(encoding="utf-8")
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return  # released meanwhile: try again
        try:
            rec = json.loads(text)
            host, pid = str(rec["host"]), int(rec["pid"])
        except (ValueError, KeyError, TypeError):
            if age < 10.0:  # being written right now by another process
                raise UserError(self.field, f"{self.folder} is being written by another sweep ({self.path})") from None
            host, pid = socket.gethostname(), -1  # unreadable and old: stale
        if host != socket.gethostname():
            raise UserError(self.field, f"{self.folder} is locked by pid {pid} on host {host} ({self.path}); "
                            "if no sweep runs there any more, delete that file")
        if _pid_running(pid):
            raise UserError(self.field, f"{self.folder} is being written by another sweep (pid {pid} on this host); "
                            "wait for it or choose another folder")
        warnings.warn(f"{self.path}: taking over the stale lock of pid {pid} (no longer running)", stacklevel=4)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def release(self) -> None:
        """Remove the lock if this object holds it."""
        if self._held:
            self._held = False
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_save_npz", "npz_bytes",
           "check_writable_folder", "FolderLock", "LOCK_NAME"]
