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

import csv
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from gepjax.errors import UserError

from .record import HISTORY_COLUMNS, SweepResult, run_best


class ResultsFolderError(UserError):
    """A results folder that is missing, incomplete or inconsistent;
    ``field`` names the file (and the message its row or key)."""


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise ResultsFolderError(str(path), f"not valid JSON ({e}); the file is damaged: rerun the sweep") from None
    except OSError as e:
        raise ResultsFolderError(str(path), f"cannot be read ({e.strerror or e})") from None


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _check_summary(path: Path) -> dict:
    s = _read_json(path)
    if not isinstance(s, dict):
        raise ResultsFolderError(str(path), "must hold a JSON object with variants, rooms, runs, generations")
    for key in ("variants", "rooms", "runs", "generations", "max_fitness", "results"):
        if key not in s:
            raise ResultsFolderError(str(path), f"has no {key!r}; the file is damaged or not a gepjax summary")
    for key in ("variants", "rooms"):
        v = s[key]
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise ResultsFolderError(str(path), f"{key} must be a non-empty list of names, got {v!r}")
        if len(set(v)) != len(v):
            raise ResultsFolderError(str(path), f"{key} repeats a name: {v!r}")
    for key in ("runs", "generations"):
        if not _is_int(s[key]) or s[key] < 1:
            raise ResultsFolderError(str(path), f"{key} must be an integer >= 1, got {s[key]!r}")
    mf = s["max_fitness"]
    if not isinstance(mf, dict) or any(not isinstance(mf.get(r), (int, float)) or isinstance(mf.get(r), bool)
                                       for r in s["rooms"]):
        raise ResultsFolderError(str(path), f"max_fitness must give a number for every room {s['rooms']}")
    res = s["results"]
    N, G = s["runs"], s["generations"]
    for v in s["variants"]:
        for r in s["rooms"]:
            cell = res.get(v) if isinstance(res, dict) else None
            cell = cell.get(r) if isinstance(cell, dict) else None
            first = cell.get("first_success") if isinstance(cell, dict) else None
            if not isinstance(first, list) or len(first) != N:
                raise ResultsFolderError(str(path), f"results[{v!r}][{r!r}].first_success must list {N} runs "
                                         f"(runs = {N}), got {first!r}")
            bad = [g for g in first if not _is_int(g) or not -1 <= g < G]
            if bad:
                raise ResultsFolderError(str(path), f"results[{v!r}][{r!r}].first_success holds {bad[0]!r}, "
                                         f"not a generation in [0, {G}) or -1 (generations = {G})")
    return s


def _read_history(path: Path, s: dict) -> tuple[np.ndarray, np.ndarray]:
    """The ``(V, R, runs, G)`` best and mean fitness of ``history.csv``, every
    row checked against ``summary.json``."""
    variants, rooms, N, G = s["variants"], s["rooms"], s["runs"], s["generations"]
    vi = {v: i for i, v in enumerate(variants)}
    ri = {r: i for i, r in enumerate(rooms)}
    seen = np.zeros((len(variants), len(rooms), N, G), bool)
    values = np.full((2, *seen.shape), np.nan)
    where = f"{path}"
    try:
        fh = open(path, newline="", encoding="utf-8")
    except FileNotFoundError:
        raise ResultsFolderError(where, "missing: the results folder is incomplete (the sweep was interrupted "
                                 "before saving, or the file was deleted); rerun the sweep") from None
    except OSError as e:
        raise ResultsFolderError(where, f"cannot be read ({e.strerror or e})") from None
    try:
        with fh:
            reader = csv.reader(fh)
            header = tuple(next(reader, ()))
            if header != HISTORY_COLUMNS:
                raise ResultsFolderError(where, f"row 1 (the header) must be {','.join(HISTORY_COLUMNS)}, "
                                         f"got {','.join(header) or 'an empty file'}")
            for line, row in enumerate(reader, start=2):
                at = f"row {line}"
                if len(row) != len(HISTORY_COLUMNS):
                    raise ResultsFolderError(where, f"{at} has {len(row)} of {len(HISTORY_COLUMNS)} columns "
                                             "(a truncated or edited file)")
                v, r, run, gen, b, m = row
                if v not in vi:
                    raise ResultsFolderError(where, f"{at}: variant {v!r} is not one of summary.json's {variants}")
                if r not in ri:
                    raise ResultsFolderError(where, f"{at}: room {r!r} is not one of summary.json's {rooms}")
                try:
                    k, g = int(run), int(gen)
                except ValueError:
                    raise ResultsFolderError(where, f"{at}: run and generation must be integers, got {run!r}, "
                                             f"{gen!r}") from None
                if not 0 <= k < N:
                    raise ResultsFolderError(where, f"{at}: run {k} is outside summary.json's runs = {N}")
                if not 0 <= g < G:
                    raise ResultsFolderError(where, f"{at}: generation {g} is outside summary.json's "
                                             f"generations = {G} (0 to {G - 1})")
                idx = (vi[v], ri[r], k, g)
                for i, (name, text) in enumerate((("best_fitness", b), ("mean_fitness", m))):
                    try:
                        values[(i, *idx)] = float(text)
                    except ValueError:
                        raise ResultsFolderError(where, f"{at}, column {name}: {text!r} is not a number") from None
                if seen[idx]:
                    raise ResultsFolderError(where, f"{at} repeats variant {v!r}, room {r!r}, run {k}, "
                                             f"generation {g}")
                seen[idx] = True
    except UnicodeDecodeError as e:
        raise ResultsFolderError(where, f"is not UTF-8 text (byte {e.start}); the file is damaged") from None
    except csv.Error as e:
        raise ResultsFolderError(where, f"not a valid CSV file ({e})") from None
    if not seen.all():
        v, r, k, g = (int(x) for x in np.argwhere(~seen)[0])
        raise ResultsFolderError(where, f"holds {int(seen.sum())} of the {seen.size} rows summary.json announces "
                                 f"({len(variants)} variants x {len(rooms)} rooms x {N} runs x {G} generations); "
                                 f"first missing: variant {variants[v]!r}, room {rooms[r]!r}, run {k}, generation "
                                 f"{g} (a truncated history.csv or an edited summary.json)")
    return values[0], values[1]


def _read_chromosomes(path: Path, s: dict) -> list[dict]:
    """The checked ``runs`` records of ``best_chromosomes.json``."""
    c = _read_json(path)
    runs = c.get("runs") if isinstance(c, dict) else None
    if not isinstance(runs, list):
        raise ResultsFolderError(str(path), "must hold a JSON object with a list 'runs'")
    for i, rec in enumerate(runs):
        ok = (isinstance(rec, dict) and rec.get("variant") in s["variants"] and rec.get("room") in s["rooms"]
              and _is_int(rec.get("run")) and 0 <= rec["run"] < s["runs"]
              and isinstance(rec.get("karva", ""), str) and isinstance(rec.get("expression", ""), str))
        if not ok:
            raise ResultsFolderError(str(path), f"runs[{i}] must name a variant, room and run of summary.json "
                                     f"and hold karva and expression strings; got {rec!r:.120}")
    return runs


def _check_npz(path: Path, s: dict) -> None:
    R, N = len(s["rooms"]), s["runs"]
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if not {"genes", "weights"} <= names:
                raise ResultsFolderError(str(path), f"must hold arrays genes and weights, holds {sorted(names)}")
            for name in ("genes", "weights"):
                shape = z[name].shape
                if shape[:2] != (R, N):
                    raise ResultsFolderError(str(path), f"{name} must start with (rooms, runs) = {(R, N)}, "
                                             f"got shape {shape}")
    except ResultsFolderError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as e:
        raise ResultsFolderError(str(path), f"not a readable .npz file ({e}); the file is damaged: rerun the "
                                 "sweep or delete it (the report then skips its figures)") from None


def _read_folder(d: Path) -> tuple[dict, SweepResult]:
    """``(summary.json, result)`` of folder ``d``, every file checked."""
    if not d.exists():
        raise ResultsFolderError(str(d), "no such results folder")
    if not d.is_dir():
        raise ResultsFolderError(str(d), "is a file, not a results folder (give the folder a sweep wrote, "
                                 "e.g. results/quick)")
    summary = d / "summary.json"
    if not summary.is_file():
        what = "is empty" if not any(d.iterdir()) else "has no summary.json"
        raise ResultsFolderError(str(d), f"{what}: not a results folder (a sweep writes summary.json, history.csv "
                                 "and config.toml there); give the --out folder of a finished sweep")
    s = _check_summary(summary)
    best, mean = _read_history(d / "history.csv", s)
    chromosomes = d / "best_chromosomes.json"
    records = _read_chromosomes(chromosomes, s) if chromosomes.exists() else None
    run = d / "run.json"
    meta = _read_json(run) if run.exists() else s.get("meta", {})
    if run.exists() and not isinstance(meta, dict):
        raise ResultsFolderError(str(run), "must hold a JSON object")
    from gepjax.experiments.names import safe_name

    names = {f"best_{safe_name(v)}.npz" for v in s["variants"]}
    for p in sorted(d.glob("best_*.npz")):
        if p.name in names:
            _check_npz(p, s)
    return s, _result(d, s, best, mean, records, meta)


def _result(d: Path, s: dict, best, mean, records: list[dict] | None, meta: dict) -> SweepResult:
    variants, rooms, N = s["variants"], s["rooms"], s["runs"]
    V, R = len(variants), len(rooms)
    first = np.array([[s["results"][v][r]["first_success"] for r in rooms] for v in variants],
                     np.int64).reshape(V, R, N)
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
    return SweepResult(variants, rooms, best, mean, [s["max_fitness"][r] for r in rooms], first >= 0, first, karva,
                       expression, config.read_text(encoding="utf-8") if config.exists() else "", meta)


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
            raise UserError(str(d), "is not a results folder (no such directory)")
        for name in ("config.toml", "summary.json", "history.csv"):
            if not (d / name).is_file():
                raise UserError(str(d / name), "missing: not a complete results folder (a sweep writes config.toml, "
                                "summary.json, history.csv and best_<variant>.npz)")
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

    def export_hook(self):
        """The problem's ``export`` hook (:class:`UserError` when it has none)."""
        hook = self.problem.hook("export")
        if hook is None:
            raise UserError("task", f"task {self.problem.name!r} has no export hook: only controllers of a problem "
                            "that declares one (wallfollow) can be exported or evaluated")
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
        with np.load(f) as z:
            return {"genes": np.asarray(z["genes"]), "weights": np.asarray(z["weights"])}

    def select(self, variant: str | None = None, room: str | None = None, run: int | None = None) -> tuple[int, int, int]:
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
