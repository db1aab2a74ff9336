"""The one reader of results folders: every file checked once, as it is
parsed, and a damaged, truncated or edited folder refused in one line naming
the file and the row or key (:class:`ResultsFolderError`).

:func:`read_results` (also :meth:`SweepResult.load`) gives the
:class:`~gepjax.experiments.results.SweepResult`; :class:`ResultsFolder`
adds the folder's config, its variants' configs and their best chromosomes
(``best_<variant>.npz``), for the commands that rebuild controllers
(``gepjax export``, ``gepjax evaluate``, the robot's studies).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gepjax.errors import UserError

from .checks import (
    ResultsFolderError,
    _check_karva,
    _check_npz,
    _check_success,
    _check_summary,
    _read_chromosomes,
    _read_history,
    _read_json,
)
from .record import SweepResult, run_best


def _variant_specs(d: Path, s: dict) -> dict | None:
    """variant label -> genome spec from the folder's ``config.toml`` (``None``
    without one; a config that cannot be loaded any more, e.g. naming a map
    file that moved, gives ``None`` too: the report does not need it)."""
    config = d / "config.toml"
    if not config.is_file():
        return None
    try:
        from gepjax.experiments.config import expand_variants, loads_config

        return {v.label: v.config.spec() for v in expand_variants(loads_config(config.read_text(encoding="utf-8")))}
    except (UserError, ValueError, OSError):
        return None


def _check_lock(d: Path) -> None:
    """Refuse a folder that a running sweep is writing; warn about a lock
    left by one that stopped."""
    from gepjax.experiments.safeio import SWAP_NAME, read_lock

    rec = read_lock(d)
    if rec is not None and not rec.own:
        if rec.live:
            raise ResultsFolderError(
                str(rec.path),
                f"a sweep is writing {d} (pid {rec.pid} on {rec.host}): wait for it to finish, then read the folder",
            )
        who = f"pid {rec.pid}, no longer running" if rec.pid is not None else "an empty or damaged lock"
        _warn_once(
            d,
            f"{rec.path}: a sweep into this folder stopped without finishing ({who}); reading the "
            "results of the last complete save",
        )
    if (d / SWAP_NAME).exists():
        raise ResultsFolderError(
            str(d / SWAP_NAME),
            "a save into this folder stopped while replacing its files: "
            "they are a mix of two runs; rerun the sweep (the same command resumes it)",
        )


_WARNED: set = set()


def _warn_once(d: Path, text: str) -> None:
    import warnings

    key = (str(d.resolve()), text)
    if key not in _WARNED:
        _WARNED.add(key)
        warnings.warn(text, UserWarning, stacklevel=3)


def _check_manifest(d: Path, s: dict) -> None:
    from gepjax.experiments.names import safe_name

    from .manifest import MANIFEST_NAME, RESULT_FILES, read_manifest, verify

    m = read_manifest(d)
    if m is None:
        _warn_once(
            d,
            f"{d}: has no {MANIFEST_NAME} (written before gepjax wrote one), so its files are read "
            "without checking that they belong together",
        )
        return
    verify(d, m, set(RESULT_FILES) | {f"best_{safe_name(v)}.npz" for v in s["variants"]})


def _read_folder(d: Path) -> tuple[dict, SweepResult]:
    """``(summary.json, result)`` of folder ``d``, every file checked."""
    from gepjax.experiments.safeio import special_kind

    kind = special_kind(d)
    if kind:
        raise ResultsFolderError(str(d), f"is {kind}, not a results folder (give the folder a sweep wrote)")
    if not d.exists():
        raise ResultsFolderError(str(d), "no such results folder")
    if not d.is_dir():
        raise ResultsFolderError(
            str(d), "is a file, not a results folder (give the folder a sweep wrote, e.g. results/quick)"
        )
    summary = d / "summary.json"
    if not summary.is_file():
        what = "is empty" if not any(d.iterdir()) else "has no summary.json"
        raise ResultsFolderError(
            str(d),
            f"{what}: not a results folder (a sweep writes summary.json, history.csv "
            "and config.toml there); give the --out folder of a finished sweep",
        )
    _check_lock(d)
    s = _check_summary(summary)
    best, mean = _read_history(d / "history.csv", s)
    for v in s["variants"]:
        for r in s["rooms"]:
            _check_success(summary, s["results"][v][r], v, r, s["results"][v][r]["first_success"])
    chromosomes = d / "best_chromosomes.json"
    records = _read_chromosomes(chromosomes, s) if chromosomes.exists() else None
    run = d / "run.json"
    meta = _read_json(run) if run.exists() else s.get("meta", {})
    if run.exists() and not isinstance(meta, dict):
        raise ResultsFolderError(str(run), "must hold a JSON object")
    result = _result(d, s, best, mean, records, meta)
    from gepjax.experiments.names import safe_name

    specs = _variant_specs(d, s) if any(d.glob("best_*.npz")) else None
    for v, label in enumerate(s["variants"]):
        p = d / f"best_{safe_name(label)}.npz"
        if p.exists():
            spec = (specs or {}).get(label)
            arrays = _check_npz(p, s, spec)
            if spec is not None:
                _check_karva(p, arrays, spec, v, s, result.best_karva if records is not None else None)
    _check_manifest(d, s)
    return s, result


def _result(d: Path, s: dict, best, mean, records: list[dict] | None, meta: dict) -> SweepResult:
    variants, rooms, N = s["variants"], s["rooms"], s["runs"]
    V, R = len(variants), len(rooms)
    first = np.array([[s["results"][v][r]["first_success"] for r in rooms] for v in variants], np.int64).reshape(
        V, R, N
    )
    karva = expression = None
    if records is not None:
        vi = {v: i for i, v in enumerate(variants)}
        ri = {r: i for i, r in enumerate(rooms)}
        karva = [[["" for _ in range(N)] for _ in range(R)] for _ in range(V)]
        expression = [[["" for _ in range(N)] for _ in range(R)] for _ in range(V)]
        for rec in records:
            v, r, n = vi[rec["variant"]], ri[rec["room"]], int(rec["run"])
            karva[v][r][n] = rec["karva"]
            expression[v][r][n] = rec["expression"]
    config = d / "config.toml"
    return SweepResult(
        variants,
        rooms,
        best,
        mean,
        [s["max_fitness"][r] for r in rooms],
        first >= 0,
        first,
        karva,
        expression,
        config.read_text(encoding="utf-8") if config.exists() else "",
        meta,
    )


def read_results(results_dir: str | os.PathLike) -> SweepResult:
    """Read a results folder written by :meth:`SweepResult.save`, checking
    every file as :func:`check_results_folder` does (``meta`` from
    ``run.json``, or from ``summary.json`` in a folder older than it).

    Raises:
        ResultsFolderError: the folder is missing, incomplete or inconsistent.
    """
    return _read_folder(Path(results_dir))[1]


def check_results_folder(results_dir: str | os.PathLike) -> dict:
    """Check that a folder holds complete, consistent sweep results before a
    report reads it.

    Checks: the folder exists and is a folder; ``summary.json`` is there,
    valid and complete (variants, rooms, runs, generations, every run's
    ``first_success``); ``history.csv`` has the right header and exactly one
    row per (variant, room, run, generation) that ``summary.json``
    announces, every value a number (a truncated file, an edited generation
    count, a foreign variant or room are found); ``best_chromosomes.json``,
    ``run.json`` and ``best_*.npz``, when present, are readable and fit.

    Args:
        results_dir: the folder a sweep wrote.

    Returns:
        The parsed ``summary.json``.

    Raises:
        ResultsFolderError: (a :class:`~gepjax.errors.UserError`) naming the
            file and the row, column or key that is wrong.
    """
    return _read_folder(Path(results_dir))[0]


class ResultsFolder:
    """A results folder's configs, best chromosomes and histories, read once
    (the source of ``gepjax export``, ``gepjax evaluate`` and the robot's
    studies).

    Attributes:
        dir: the folder.
        config: its ``config.toml``, loaded.
        result: its :class:`~gepjax.experiments.results.SweepResult`
            (:func:`read_results`).
        variants: variant label -> the variant's scalar config.
        problem: the config's registered problem.

    Args:
        directory: the folder a sweep wrote.
        need_export: refuse a problem without an ``export`` hook (a folder
            whose controllers cannot be rebuilt) at once.
        result: the folder's results, when a caller has read them already
            (a report's hooks), so that they are not read twice.
    """

    def __init__(self, directory, need_export: bool = False, result: SweepResult | None = None):
        from gepjax.experiments.config import ConfigError, expand_variants, load_config

        d = Path(directory)
        if not d.is_dir():
            what = "a file" if d.is_file() else "no such directory" if not d.exists() else "not a folder"
            raise UserError(str(d), f"is not a results folder ({what})")
        for name in ("config.toml", "summary.json", "history.csv"):
            if not (d / name).is_file():
                raise UserError(
                    str(d / name),
                    "missing: not a complete results folder (a sweep writes config.toml, "
                    "summary.json, history.csv and best_<variant>.npz)",
                )
        self.dir = d
        try:
            self.config = load_config(d / "config.toml")
        except ConfigError as e:
            raise UserError(str(d / "config.toml"), str(e)) from None
        self.result = read_results(d) if result is None else result
        self.variants = {v.label: v.config for v in expand_variants(self.config)}
        self.problem = self.config.problem
        if need_export:
            self.export_hook()
        res = self.result
        # Rebuilding controllers needs the config that wrote the arrays (a report's figures do not).
        if need_export and (list(self.variants) != list(res.variants) or self.config.runs != res.n_runs):
            raise UserError(
                str(d / "config.toml"),
                f"does not belong to this results folder: its variants "
                f"{list(self.variants)} and runs = {self.config.runs} are not summary.json's "
                f"{list(res.variants)} and runs = {res.n_runs} (a config.toml of another run)",
            )

    def export_hook(self):
        """The problem's ``export`` hook (:class:`UserError` when it has none)."""
        hook = self.problem.hook("export")
        if hook is None:
            raise UserError(
                "task",
                f"task {self.problem.name!r} has no export hook: only controllers of a problem "
                "that declares one (wallfollow) can be exported or evaluated",
            )
        return hook

    def _arrays_file(self, variant: str) -> Path:
        from gepjax.experiments.names import safe_name

        return self.dir / f"best_{safe_name(variant)}.npz"

    def has_arrays(self, variant: str) -> bool:
        """Whether the folder holds the best chromosomes of ``variant``."""
        return self._arrays_file(variant).is_file()

    def arrays(self, variant: str) -> dict:
        """``{"genes", "weights"}``: the best chromosome of every (room, run)
        of ``variant`` (``best_<variant>.npz``)."""
        f = self._arrays_file(variant)
        if not f.is_file():
            raise UserError(str(f), f"missing: the results folder holds no best chromosomes of variant {variant!r}")
        res = self.result
        s = {"rooms": res.rooms, "runs": res.n_runs}
        return _check_npz(f, s, self.variants[variant].spec() if variant in self.variants else None)

    def select(
        self, variant: str | None = None, room: str | None = None, run: int | None = None
    ) -> tuple[int, int, int]:
        """``(variant, room, run)`` indices: the given ones, the others chosen
        by the highest best fitness over the room's maximum (ties: the first
        in (variant, room, run) order)."""
        res = self.result
        vs = list(range(len(res.variants)))
        rs = list(range(len(res.rooms)))
        ks = list(range(res.n_runs))
        if variant is not None:
            if variant not in res.variants:
                raise UserError("variant", f"{variant!r} is not in {self.dir}; variants: {', '.join(res.variants)}")
            vs = [res.variants.index(variant)]
        if room is not None:
            if room not in res.rooms:
                raise UserError("room", f"{room!r} is not a room of {self.dir}; rooms: {', '.join(res.rooms)}")
            rs = [res.rooms.index(room)]
        if run is not None:
            if not 0 <= int(run) < res.n_runs:
                raise UserError("run", f"must be in 0..{res.n_runs - 1}, got {run}")
            ks = [int(run)]
        best = run_best(res.best_fitness)
        score = best / np.where(res.max_fitness == 0, 1.0, np.abs(res.max_fitness))[None, :, None]
        top = None
        for v in vs:
            for r in rs:
                for k in ks:
                    if top is None or score[v, r, k] > score[top]:
                        top = (v, r, k)
        return top

    def document(self, v: int, r: int, k: int, arrays: dict | None = None) -> dict:
        """The controller document of run ``k`` of variant ``v`` in room ``r``
        (:func:`gepjax.experiments.export.run_document`)."""
        from gepjax.experiments.export import run_document

        return run_document(self, v, r, k, arrays)


__all__ = ["ResultsFolder", "ResultsFolderError", "check_results_folder", "read_results"]
