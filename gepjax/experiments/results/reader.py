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
    if not isinstance(mf, dict) or any(
        not isinstance(mf.get(r), (int, float)) or isinstance(mf.get(r), bool) for r in s["rooms"]
    ):
        raise ResultsFolderError(str(path), f"max_fitness must give a number for every room {s['rooms']}")
    res = s["results"]
    N, G = s["runs"], s["generations"]
    for v in s["variants"]:
        for r in s["rooms"]:
            cell = res.get(v) if isinstance(res, dict) else None
            cell = cell.get(r) if isinstance(cell, dict) else None
            first = cell.get("first_success") if isinstance(cell, dict) else None
            if not isinstance(first, list) or len(first) != N:
                raise ResultsFolderError(
                    str(path), f"results[{v!r}][{r!r}].first_success must list {N} runs (runs = {N}), got {first!r}"
                )
            bad = [g for g in first if not _is_int(g) or not -1 <= g < G]
            if bad:
                raise ResultsFolderError(
                    str(path),
                    f"results[{v!r}][{r!r}].first_success holds {bad[0]!r}, "
                    f"not a generation in [0, {G}) or -1 (generations = {G})",
                )
    return s


def _check_success(path: Path, cell: dict, v: str, r: str, first: list) -> None:
    """The success counts of one (variant, room) agree with its runs'
    ``first_success``."""
    n = sum(g >= 0 for g in first)
    rate = n / len(first)
    want = {"successes": n, "runs": len(first), "success_rate": rate, "success_percent": round(100.0 * rate, 6)}
    for key, value in want.items():
        got = cell.get(key, value)
        if isinstance(got, bool) or not isinstance(got, (int, float)) or abs(got - value) > 1e-9 * max(1.0, value):
            raise ResultsFolderError(
                str(path),
                f"results[{v!r}][{r!r}].{key} is {got!r}, but first_success "
                f"gives {value!r} ({n} of {len(first)} runs succeeded): an edited summary.json",
            )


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
        raise ResultsFolderError(
            where,
            "missing: the results folder is incomplete (the sweep was interrupted "
            "before saving, or the file was deleted); rerun the sweep",
        ) from None
    except OSError as e:
        raise ResultsFolderError(where, f"cannot be read ({e.strerror or e})") from None
    try:
        with fh:
            reader = csv.reader(fh)
            header = tuple(next(reader, ()))
            if header != HISTORY_COLUMNS:
                raise ResultsFolderError(
                    where,
                    f"row 1 (the header) must be {','.join(HISTORY_COLUMNS)}, "
                    f"got {','.join(header) or 'an empty file'}",
                )
            for line, row in enumerate(reader, start=2):
                at = f"row {line}"
                if len(row) != len(HISTORY_COLUMNS):
                    raise ResultsFolderError(
                        where, f"{at} has {len(row)} of {len(HISTORY_COLUMNS)} columns (a truncated or edited file)"
                    )
                v, r, run, gen, b, m = row
                if v not in vi:
                    raise ResultsFolderError(where, f"{at}: variant {v!r} is not one of summary.json's {variants}")
                if r not in ri:
                    raise ResultsFolderError(where, f"{at}: room {r!r} is not one of summary.json's {rooms}")
                try:
                    k, g = int(run), int(gen)
                except ValueError:
                    raise ResultsFolderError(
                        where, f"{at}: run and generation must be integers, got {run!r}, {gen!r}"
                    ) from None
                if not 0 <= k < N:
                    raise ResultsFolderError(where, f"{at}: run {k} is outside summary.json's runs = {N}")
                if not 0 <= g < G:
                    raise ResultsFolderError(
                        where, f"{at}: generation {g} is outside summary.json's generations = {G} (0 to {G - 1})"
                    )
                idx = (vi[v], ri[r], k, g)
                for i, (name, text) in enumerate((("best_fitness", b), ("mean_fitness", m))):
                    try:
                        values[(i, *idx)] = float(text)
                    except ValueError:
                        raise ResultsFolderError(where, f"{at}, column {name}: {text!r} is not a number") from None
                # A generation without one finite fitness is written as best -inf, mean nan (evolve's rule);
                # any other non-finite value was not written by a sweep.
                bf, mf = values[(0, *idx)], values[(1, *idx)]
                if not (np.isfinite(bf) and np.isfinite(mf)) and not (bf == -np.inf and np.isnan(mf)):
                    name, text = ("best_fitness", b) if not np.isfinite(bf) else ("mean_fitness", m)
                    raise ResultsFolderError(
                        where,
                        f"{at}, column {name}: {text!r} is not a finite number (a "
                        "sweep writes a non-finite value only as best -inf with mean nan)",
                    )
                if seen[idx]:
                    raise ResultsFolderError(where, f"{at} repeats variant {v!r}, room {r!r}, run {k}, generation {g}")
                seen[idx] = True
    except UnicodeDecodeError as e:
        raise ResultsFolderError(where, f"is not UTF-8 text (byte {e.start}); the file is damaged") from None
    except csv.Error as e:
        raise ResultsFolderError(where, f"not a valid CSV file ({e})") from None
    if not seen.all():
        v, r, k, g = (int(x) for x in np.argwhere(~seen)[0])
        raise ResultsFolderError(
            where,
            f"holds {int(seen.sum())} of the {seen.size} rows summary.json announces "
            f"({len(variants)} variants x {len(rooms)} rooms x {N} runs x {G} generations); "
            f"first missing: variant {variants[v]!r}, room {rooms[r]!r}, run {k}, generation "
            f"{g} (a truncated history.csv or an edited summary.json)",
        )
    return values[0], values[1]


def _read_chromosomes(path: Path, s: dict) -> list[dict]:
    """The checked ``runs`` records of ``best_chromosomes.json``."""
    c = _read_json(path)
    runs = c.get("runs") if isinstance(c, dict) else None
    if not isinstance(runs, list):
        raise ResultsFolderError(str(path), "must hold a JSON object with a list 'runs'")
    for i, rec in enumerate(runs):
        ok = (
            isinstance(rec, dict)
            and rec.get("variant") in s["variants"]
            and rec.get("room") in s["rooms"]
            and _is_int(rec.get("run"))
            and 0 <= rec["run"] < s["runs"]
            and isinstance(rec.get("karva", ""), str)
            and isinstance(rec.get("expression", ""), str)
        )
        if not ok:
            raise ResultsFolderError(
                str(path),
                f"runs[{i}] must name a variant, room and run of summary.json "
                f"and hold karva and expression strings; got {rec!r:.120}",
            )
    return runs


def _check_npz(path: Path, s: dict, spec=None) -> dict:
    """The ``{"genes", "weights"}`` of a ``best_<variant>.npz``, checked:
    shapes ``(rooms, runs, ...)``, integer genes and finite float weights,
    and with the variant's genome ``spec`` the exact shapes, every gene
    position's range (head: any symbol, tail: terminals only, Dw/Dt: weight
    indices) and the weight range."""
    R, N = len(s["rooms"]), s["runs"]
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if not {"genes", "weights"} <= names:
                raise ResultsFolderError(str(path), f"must hold arrays genes and weights, holds {sorted(names)}")
            arrays = {name: np.asarray(z[name]) for name in ("genes", "weights")}
    except ResultsFolderError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as e:
        raise ResultsFolderError(
            str(path),
            f"not a readable .npz file ({e}); the file is damaged: rerun the "
            "sweep or delete it (the report then skips its figures)",
        ) from None
    genes, weights = arrays["genes"], arrays["weights"]
    if spec is not None:
        want = {"genes": (R, N, spec.n_genes, spec.gene_len), "weights": (R, N, spec.n_genes, spec.array_size)}
    else:
        want = {name: (R, N) + a.shape[2:] for name, a in arrays.items()}
    for name, a in arrays.items():
        if a.shape != want[name] or a.ndim != 4:
            raise ResultsFolderError(
                str(path),
                f"{name} must have shape (rooms, runs, genes, length) = "
                f"{want[name] if a.ndim == 4 else (R, N, '...')}, got {a.shape}",
            )
    if genes.dtype.kind not in "iu":
        raise ResultsFolderError(str(path), f"genes must be integers (symbol and weight indices), got {genes.dtype}")
    if weights.dtype.kind != "f":
        raise ResultsFolderError(str(path), f"weights must be floats, got {weights.dtype}")
    if not np.isfinite(weights).all():
        at = tuple(int(i) for i in np.argwhere(~np.isfinite(weights))[0])
        raise ResultsFolderError(str(path), f"weights{list(at)} is {weights[at]}: weights must be finite")
    if spec is None:
        return arrays
    F, S, A = spec.n_functions, spec.n_symbols, max(spec.array_size, 1)
    low = np.array([0] * spec.head + [F] * spec.tail + [0] * (spec.dw_len + spec.dt_len))
    high = np.array([S] * spec.expr_len + [A] * (spec.dw_len + spec.dt_len))
    bad = (genes < low) | (genes >= high)
    if bad.any():
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        pos = at[-1]
        part = "head" if pos < spec.head else "tail" if pos < spec.expr_len else "Dw/Dt domain"
        allowed = {
            "head": f"a symbol in [0, {S})",
            "tail": f"a terminal in [{F}, {S}) (no function in the tail)",
            "Dw/Dt domain": f"a weight index in [0, {A})",
        }[part]
        raise ResultsFolderError(
            str(path), f"genes{list(at)} = {int(genes[at])} at {part} position {pos}: must be {allowed}"
        )
    if spec.array_size:
        lo, hi = (float(np.float32(x)) for x in spec.weight_range)
        out = (weights < lo) | (weights > hi)
        if out.any():
            at = tuple(int(i) for i in np.argwhere(out)[0])
            raise ResultsFolderError(
                str(path), f"weights{list(at)} = {float(weights[at])} is outside weight_range [{lo:g}, {hi:g}]"
            )
    return arrays


def _check_karva(path: Path, arrays: dict, spec, v: int, s: dict, karva: list | None) -> None:
    """The Karva strings of ``best_chromosomes.json`` are the npz genes'."""
    if karva is None:
        return
    from gepjax.karva import to_karvas

    R, N = len(s["rooms"]), s["runs"]
    texts = to_karvas(spec, arrays["genes"].reshape((R * N,) + arrays["genes"].shape[2:]))
    for r in range(R):
        for k in range(N):
            written = karva[v][r][k]
            if written and written != " | ".join(texts[r * N + k]):
                raise ResultsFolderError(
                    str(path.with_name("best_chromosomes.json")),
                    f"the karva of variant "
                    f"{s['variants'][v]!r}, room {s['rooms'][r]!r}, run {k} is not the "
                    f"chromosome in {path.name}: one of the two files was edited or copied "
                    "from another run",
                )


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
