"""The sweep's files: file-name checks, the results and checkpoint folders' guards and locks, saving a result."""

from __future__ import annotations

import contextlib
import pathlib
import warnings
from typing import Sequence

import jax

from gepjax.errors import UserError
from gepjax.experiments import checkpoint as ckpt
from gepjax.experiments import safeio
from gepjax.experiments.config import Config, ConfigError, loads_config
from gepjax.experiments.names import safe_name
from gepjax.experiments.results import SweepResult
from gepjax.experiments.variants import Variant
from gepjax.task import Instance

# The longest file-name part a label or room may give: a file name joins up
# to three of them (an evaluation's trajectory_<variant>_<room>_run<k>_<test
# room>.gif) plus a temporary-name suffix, and must stay under the 255 bytes
# of NAME_MAX.
MAX_NAME_PART = 64


def _check_file_names(variants: Sequence[Variant], instances: Sequence[Instance]) -> None:
    """Refuse labels or rooms that would write to the same file, or to a file
    name too long for the file system (before anything runs)."""
    for field, labels in (("variants", [v.label for v in variants]), ("rooms", [i.name for i in instances])):
        seen: dict[str, str] = {}
        for label in labels:
            n = len(safe_name(label).encode("utf-8"))
            if n > MAX_NAME_PART:
                what = "label" if field == "variants" else "room"
                raise ConfigError(
                    field,
                    f"the {what} {label[:40]!r}... gives a file-name part of {n} bytes, over "
                    f"{MAX_NAME_PART} (file names must stay under the file system's 255-byte limit); "
                    f"shorten it",
                )
            other = seen.setdefault(safe_name(label), label)
            if other != label:
                raise ConfigError(
                    field, f"{other!r} and {label!r} give the same file name {safe_name(label)!r}; rename one"
                )


def _checkpoint_folder(c_first: Config, out, checkpoint_dir):
    """The checkpoint folder of a sweep, or ``None`` when it saves none."""
    if c_first.checkpoint_every == 0:
        if checkpoint_dir is not None:
            warnings.warn(
                f"checkpoint_dir {checkpoint_dir} is ignored: checkpoint_every = 0 saves no checkpoints; "
                f"set checkpoint_every (--set checkpoint_every={c_first.chunk}) to save them there",
                UserWarning,
                stacklevel=3,
            )
        return None
    if checkpoint_dir is None and out is not None:
        checkpoint_dir = pathlib.Path(out) / "checkpoints"
    ckpt.check_shared_folder(checkpoint_dir)
    return checkpoint_dir


def _open_folders(locks: contextlib.ExitStack, cfg: Config, out, checkpoint_dir, overwrite: bool):
    """Check and lock the results and checkpoint folders (until ``locks``
    closes); refuse results of another config in ``out``."""
    if out is not None:
        out = safeio.check_writable_folder(out, "out")
        locks.enter_context(safeio.FolderLock(out, "out"))
        _check_results_folder(out, cfg, overwrite)
    if checkpoint_dir is not None:
        checkpoint_dir = safeio.check_writable_folder(checkpoint_dir, "checkpoint_dir")
        inside = out is not None and (
            out.resolve() == checkpoint_dir.resolve() or out.resolve() in checkpoint_dir.resolve().parents
        )
        if not inside and jax.process_index() == 0:  # one lock for the processes of a sweep, which share the folder
            locks.enter_context(safeio.FolderLock(checkpoint_dir, "checkpoint_dir"))
    return out, checkpoint_dir


def _comparable(cfg: Config) -> dict:
    d = cfg.to_dict()
    for k in ckpt.RESUMABLE_FIELDS:
        d.pop(k, None)
    return d


def _check_results_folder(out: pathlib.Path, cfg: Config, overwrite: bool) -> None:
    """Refuse to replace the results of another config (or of more
    generations of this one) unless ``overwrite``."""
    old = out / "config.toml"
    if overwrite or not (old.exists() or (out / "summary.json").exists()):
        return
    how = "pass overwrite=True (--overwrite) to replace them, or choose another folder"
    try:
        prev = loads_config(old.read_text(encoding="utf-8"))
    except Exception:  # missing, unreadable or from another gepjax: not this config
        raise UserError("out", f"{out} holds results of another config; {how}") from None
    a, b = _comparable(prev), _comparable(cfg)
    for key in list(b) + [k for k in a if k not in b]:
        if a.get(key) != b.get(key):
            shown = (
                "a different [[variants]] list" if key == "variants" else f"{key} = {a.get(key)!r}, not {b.get(key)!r}"
            )
            raise UserError("out", f"{out} holds results of another config ({shown}); {how}")
    if prev.generations > cfg.generations:
        raise UserError(
            "out",
            f"{out} holds {prev.generations} generations of this config, more than generations = "
            f"{cfg.generations}; set generations >= {prev.generations}, or {how}",
        )


def save(result: SweepResult, out, report: bool = False) -> pathlib.Path:
    """Write the results folder: :meth:`SweepResult.save`, the best
    chromosomes as arrays (``best_<variant>.npz``, byte-reproducible; stale
    ones of variants no longer in the result are removed) and
    ``manifest.json``, all replaced as one unit, then, with ``report``, the
    report.

    Args:
        result: the result (its ``best_arrays`` hold variant label ->
            ``{"genes", "weights"}``; empty for a loaded result).
        out: the results folder.
        report: also write the report.

    Returns:
        The folder as a :class:`pathlib.Path`.
    """
    out = pathlib.Path(out)
    result.save(out)  # one unit: the npz and manifest.json with the rest
    if report:
        from gepjax.experiments import report as rep

        rep.report(out)
    return out
