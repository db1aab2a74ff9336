"""The manifest of a results folder: ``manifest.json``, the SHA-256 of every
results file a sweep wrote and the config's fingerprint, written last, so
the files of one run can be told from files of another.

``manifest.json`` holds ``{"format": 1, "fingerprint": <SHA-256 of
config.toml>, "files": {name: SHA-256}}`` over ``config.toml``,
``history.csv``, ``summary.json``, ``success.md``/``.csv``,
``best_chromosomes.json``/``.md`` and every ``best_<variant>.npz``.
``run.json`` (times, machine) and the report's figures and tables are not
listed: they differ between two runs of one command or are rewritten by
``gepjax report``, while the manifest itself stays byte-identical.

The one results reader (:mod:`.reader`) verifies it and refuses, naming
the file, a folder whose files do not match it; a folder without one
(written before the manifest existed) is read with a one-line warning.

``python -m gepjax.experiments.results.manifest DIR ...`` adds a manifest
to such an older folder after checking every file as the reader does; it
refuses a folder that already has one.  Run it only on folders you trust:
it declares their files to belong together.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from gepjax.errors import UserError

MANIFEST_NAME = "manifest.json"
FORMAT = 1
# Written by a sweep; listed in the manifest when present.
RESULT_FILES = (
    "config.toml",
    "history.csv",
    "summary.json",
    "success.md",
    "success.csv",
    "best_chromosomes.json",
    "best_chromosomes.md",
)


def sha256(data: bytes) -> str:
    """The hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def manifest_bytes(files: dict[str, bytes]) -> bytes:
    """``manifest.json``'s content for the results files ``files`` (name ->
    content; names outside :data:`RESULT_FILES` and ``best_*.npz`` are left
    out).

    Args:
        files: the folder's files as they are written.

    Returns:
        The JSON bytes (sorted keys: two equal folders give equal bytes).
    """
    listed = {n: sha256(b) for n, b in sorted(files.items()) if covered(n)}
    doc = {"format": FORMAT, "fingerprint": listed.get("config.toml"), "files": listed}
    return (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()


def covered(name: str) -> bool:
    """Whether the manifest lists a file of this name."""
    return name in RESULT_FILES or (name.startswith("best_") and name.endswith(".npz"))


def read_manifest(d: Path) -> dict | None:
    """The folder's checked manifest, or ``None`` when it has none.

    Raises:
        UserError: naming ``manifest.json`` when it is damaged.
    """
    p = d / MANIFEST_NAME
    if not p.exists():
        return None
    try:
        m = json.loads(p.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise UserError(str(p), f"not valid JSON ({e}); the folder's manifest is damaged: rerun the sweep") from None
    except OSError as e:
        raise UserError(str(p), f"cannot be read ({e.strerror or e})") from None
    files = m.get("files") if isinstance(m, dict) else None
    if (
        not isinstance(files, dict)
        or m.get("format") != FORMAT
        or not all(isinstance(k, str) and isinstance(v, str) and len(v) == 64 for k, v in files.items())
    ):
        raise UserError(
            str(p),
            f"must hold {{'format': {FORMAT}, 'fingerprint', 'files': {{name: SHA-256}}}}; "
            "the manifest is damaged or from another gepjax: rerun the sweep",
        )
    if m.get("fingerprint") != files.get("config.toml"):
        raise UserError(str(p), "its fingerprint is not the SHA-256 of config.toml it lists; the manifest was edited")
    return m


def verify(d: Path, manifest: dict, expected: set[str]) -> None:
    """Refuse a folder whose files do not match its manifest.

    Args:
        d: the folder.
        manifest: :func:`read_manifest`'s.
        expected: file names the folder's summary implies (its variants'
            ``best_*.npz`` among them) that must be listed when present.

    Raises:
        UserError: naming the first file that is missing, unlisted or
            different.
    """
    files = manifest["files"]
    for name in sorted(files):
        p = d / name
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            raise UserError(
                str(p),
                f"missing, but {MANIFEST_NAME} lists it: the folder is incomplete (a file was "
                "deleted, or a save was interrupted); rerun the sweep",
            ) from None
        except OSError as e:
            raise UserError(str(p), f"cannot be read ({e.strerror or e})") from None
        if sha256(data) != files[name]:
            raise UserError(
                str(p),
                f"does not belong to this results folder: its SHA-256 differs from the one in "
                f"{MANIFEST_NAME} (the file was edited, copied from another run, or a save was "
                "interrupted); rerun the sweep",
            )
    for name in sorted(expected - set(files)):
        if (d / name).exists():
            raise UserError(
                str(d / name),
                f"is not listed in {MANIFEST_NAME}: it was not written by the sweep "
                "that wrote this folder (copied from another run?); remove it or rerun the sweep",
            )


def add_manifest(directory: str | os.PathLike) -> Path:
    """Write ``manifest.json`` for a folder written before the manifest
    existed, after checking every file as the results reader does.

    Args:
        directory: the results folder.

    Returns:
        The manifest's path.

    Raises:
        UserError: a damaged folder, or one that has a manifest already.
    """
    from gepjax.experiments.safeio import atomic_write_bytes

    from .reader import check_results_folder

    d = Path(directory)
    if (d / MANIFEST_NAME).exists():
        raise UserError(str(d / MANIFEST_NAME), "exists already; a folder's manifest is written once, by its sweep")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "has no manifest": the reason to be here
        check_results_folder(d)
    files = {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file() and covered(p.name)}
    return atomic_write_bytes(d / MANIFEST_NAME, manifest_bytes(files))


def main(argv=None) -> int:
    """``python -m gepjax.experiments.results.manifest DIR ...``."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or any(a.startswith("-") for a in argv):
        print(
            "usage: python -m gepjax.experiments.results.manifest RESULTS_DIR ...  (adds manifest.json to results "
            "folders written before it existed)",
            file=sys.stderr,
        )
        return 2
    for a in argv:
        try:
            print(add_manifest(a))
        except UserError as e:
            print(f"gepjax: {' '.join(str(e).split())}", file=sys.stderr)
            return 2
    return 0


__all__ = [
    "MANIFEST_NAME",
    "RESULT_FILES",
    "add_manifest",
    "covered",
    "manifest_bytes",
    "read_manifest",
    "sha256",
    "verify",
]

if __name__ == "__main__":
    sys.exit(main())
