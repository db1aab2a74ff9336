"""The results of a sweep: :class:`SweepResult`, labelled fitness
histories, success (Table IV) and the best chromosomes, and their files
(see :mod:`gepjax.experiments.results`)."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gepjax.experiments._text import csv_text, jsonable, md_table
from gepjax.experiments.safeio import npz_bytes, replace_files

HISTORY_COLUMNS = ("variant", "room", "run", "generation", "best_fitness", "mean_fitness")
# Table I: the maximum fitness of each room = its number of wall-adjacent cells.
TABLE_I_MAX = {"env1": 72.0, "env2": 76.0}


def success_from_history(
    best_fitness: np.ndarray, max_fitness: np.ndarray, level=None
) -> tuple[np.ndarray, np.ndarray]:
    """The success predicate on a history (the one rule of
    :func:`gepjax.task.success_level`).

    Args:
        best_fitness: ``(V, R, runs, G)`` best fitness of each generation.
        max_fitness: ``(R,)`` the rooms' maxima.
        level: ``(R,)`` or ``(V, R)`` fitness a run must reach; default
            ``max_fitness - gepjax.task.SUCCESS_TOL`` (what
            ``success_level`` gives a task without a level of its own).

    Returns:
        ``success (V, R, runs)`` bool (the run reached the level at some
        generation) and ``first_success (V, R, runs)`` int (the first such
        generation, -1 if never)."""
    from gepjax.task import SUCCESS_TOL

    best = np.asarray(best_fitness, np.float64)
    if level is None:
        level = np.asarray(max_fitness, np.float64) - SUCCESS_TOL
    level = np.asarray(level, np.float64)
    target = level[None, :, None, None] if level.ndim == 1 else level[:, :, None, None]
    hit = best >= target  # NaN compares False: never a success
    success = hit.any(axis=-1)
    first = np.where(success, hit.argmax(axis=-1), -1)
    return success, first.astype(np.int64)


def _nested(value, shape, name) -> list:
    """A [V][R][run] nested list of str (empty strings when ``None``)."""
    V, R, N = shape
    if value is None:
        return [[["" for _ in range(N)] for _ in range(R)] for _ in range(V)]
    arr = np.asarray(value, dtype=object)
    if arr.shape != (V, R, N):
        raise ValueError(f"{name} must be nested [variant][room][run] of shape {(V, R, N)}, got {arr.shape}")
    return [[[str(arr[v, r, n]) for n in range(N)] for r in range(R)] for v in range(V)]


def run_best(best_fitness: np.ndarray) -> np.ndarray:
    """The best fitness of each run over its generations (NaN never wins)."""
    return np.max(np.where(np.isnan(best_fitness), -np.inf, best_fitness), axis=-1)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclasses.dataclass
class SweepResult:
    """Labelled results of a sweep (section V: Table IV, Figures 5-8).

    Arrays: ``best_fitness`` and ``mean_fitness`` float64 ``(V, R, runs,
    G)``: the best and the mean population fitness of each generation (with
    elitism the best is monotone); ``max_fitness`` ``(R,)`` the rooms'
    maxima (Table I: 72 and 76); ``success`` bool and ``first_success`` int
    ``(V, R, runs)`` (see :func:`success_from_history`).  ``best_karva`` and
    ``best_expression``: nested lists ``[V][R][run]`` of str, the best
    chromosome of each run in Karva notation (genes joined by ``" | "``) and
    as a readable network.  ``config_toml``: the resolved config; ``meta``:
    JSON-able facts of the run (wall time, machine, ...), saved to
    ``run.json``.

    Build it with :meth:`from_history` (success computed) or directly."""

    variants: list[str]
    rooms: list[str]
    best_fitness: np.ndarray
    mean_fitness: np.ndarray
    max_fitness: np.ndarray
    success: np.ndarray
    first_success: np.ndarray
    best_karva: list
    best_expression: list
    config_toml: str = ""
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    # variant label -> {"genes", "weights"}: every run's best chromosome as arrays (a sweep's, saved as
    # best_<variant>.npz; empty for a loaded result)
    best_arrays: dict[str, dict[str, np.ndarray]] = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self.variants = [str(v) for v in self.variants]
        self.rooms = [str(r) for r in self.rooms]
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variant labels must be unique, got {self.variants}")
        if len(set(self.rooms)) != len(self.rooms):
            raise ValueError(f"room names must be unique, got {self.rooms}")
        self.best_fitness = np.asarray(self.best_fitness, np.float64)
        self.mean_fitness = np.asarray(self.mean_fitness, np.float64)
        self.max_fitness = np.asarray(self.max_fitness, np.float64).reshape(-1)
        V, R = len(self.variants), len(self.rooms)
        if self.best_fitness.ndim != 4 or self.best_fitness.shape[:2] != (V, R):
            raise ValueError(f"best_fitness must be (V={V}, R={R}, runs, G), got {self.best_fitness.shape}")
        if self.mean_fitness.shape != self.best_fitness.shape:
            raise ValueError(
                f"mean_fitness must match best_fitness {self.best_fitness.shape}, got {self.mean_fitness.shape}"
            )
        if self.max_fitness.shape != (R,):
            raise ValueError(f"max_fitness must be (R={R},), got {self.max_fitness.shape}")
        shape3 = self.best_fitness.shape[:3]
        self.success = np.asarray(self.success, bool)
        self.first_success = np.asarray(self.first_success, np.int64)
        for name in ("success", "first_success"):
            if getattr(self, name).shape != shape3:
                raise ValueError(f"{name} must be (V, R, runs) = {shape3}, got {getattr(self, name).shape}")
        self.best_karva = _nested(self.best_karva, shape3, "best_karva")
        self.best_expression = _nested(self.best_expression, shape3, "best_expression")
        self.meta = dict(self.meta or {})

    @classmethod
    def from_history(
        cls,
        variants: Sequence[str],
        rooms: Sequence[str],
        best_fitness,
        mean_fitness,
        max_fitness,
        *,
        best_karva=None,
        best_expression=None,
        config_toml: str = "",
        meta: dict | None = None,
        level=None,
    ) -> "SweepResult":
        """A result with ``success`` and ``first_success`` computed from the
        history (:func:`success_from_history`; ``level`` as there)."""
        success, first = success_from_history(best_fitness, max_fitness, level)
        return cls(
            list(variants),
            list(rooms),
            best_fitness,
            mean_fitness,
            max_fitness,
            success,
            first,
            best_karva,
            best_expression,
            config_toml,
            dict(meta or {}),
        )

    # --- shape -------------------------------------------------------------
    @property
    def n_runs(self) -> int:
        return self.best_fitness.shape[2]

    @property
    def n_generations(self) -> int:
        return self.best_fitness.shape[3]

    # --- derived tables ------------------------------------------------------
    def success_rates(self) -> np.ndarray:
        """``(V, R)`` fraction of runs that succeeded (Table IV / 100)."""
        return self.success.mean(axis=2)

    def final_best(self) -> np.ndarray:
        """``(V, R, runs)`` best fitness of the last generation (with elitism,
        the best of the run)."""
        return self.best_fitness[..., -1]

    def success_table(self, fmt: str = "md") -> str:
        """Table IV's layout: rows rooms, columns variants, % success.
        ``fmt``: ``"md"`` (Markdown) or ``"csv"``."""
        pct = 100.0 * self.success_rates()  # (V, R)
        if fmt == "csv":
            return csv_text(
                ["room", *self.variants],
                ([room, *(f"{pct[v, r]:.1f}" for v in range(len(self.variants)))] for r, room in enumerate(self.rooms)),
            )
        if fmt != "md":
            raise ValueError(f"fmt must be 'md' or 'csv', got {fmt!r}")
        table = md_table(
            ["room", *self.variants],
            ([room, *(f"{pct[v, r]:.1f}" for v in range(len(self.variants)))] for r, room in enumerate(self.rooms)),
        )
        maxima = ", ".join(f"{r}: {m:g}" for r, m in zip(self.rooms, self.max_fitness))
        note = f"\n% of {self.n_runs} runs reaching the room's maximum fitness ({maxima}).\n"
        return table + note

    def summary(self) -> dict[str, Any]:
        """The content of ``summary.json``."""
        fb = self.final_best()
        fm = self.mean_fitness[..., -1]
        results: dict[str, Any] = {}
        for v, var in enumerate(self.variants):
            results[var] = {}
            for r, room in enumerate(self.rooms):
                x = fb[v, r]
                results[var][room] = {
                    "success_rate": float(self.success[v, r].mean()),
                    "success_percent": round(100.0 * float(self.success[v, r].mean()), 6),
                    "successes": int(self.success[v, r].sum()),
                    "runs": self.n_runs,
                    "final_best_mean": _finite_or_none(float(np.mean(x))),
                    "final_best_std": _finite_or_none(float(np.std(x, ddof=1))) if x.size > 1 else None,
                    "final_mean_mean": _finite_or_none(float(np.mean(fm[v, r]))),
                    "first_success": [int(g) for g in self.first_success[v, r]],
                }
        return {
            "variants": self.variants,
            "rooms": self.rooms,
            "max_fitness": {room: float(m) for room, m in zip(self.rooms, self.max_fitness)},
            "runs": self.n_runs,
            "generations": self.n_generations,
            "results": results,
        }

    # --- combining ----------------------------------------------------------
    @classmethod
    def concat(cls, parts: Sequence["SweepResult"], order: Sequence[str] | None = None) -> "SweepResult":
        """Join results along the variant axis (e.g. one per compiled
        program), optionally reordered to ``order`` (the config's variant
        order).  Parts must share rooms, maxima, runs and generations; the
        first part's ``config_toml`` and merged ``meta`` are kept."""
        if not parts:
            raise ValueError("concat needs at least one SweepResult")
        first = parts[0]
        for p in parts[1:]:
            if p.rooms != first.rooms or not np.array_equal(p.max_fitness, first.max_fitness):
                raise ValueError(f"parts must share rooms and max_fitness: {p.rooms} vs {first.rooms}")
            if p.best_fitness.shape[2:] != first.best_fitness.shape[2:]:
                raise ValueError(
                    f"parts must share (runs, G): {p.best_fitness.shape[2:]} vs {first.best_fitness.shape[2:]}"
                )
        variants = [v for p in parts for v in p.variants]
        index = list(range(len(variants))) if order is None else [variants.index(v) for v in order]
        if order is not None and sorted(index) != list(range(len(variants))):
            raise ValueError(f"order must be a permutation of {variants}, got {list(order)}")

        def cat(name):
            return np.concatenate([getattr(p, name) for p in parts])[index]

        def nested(name):
            joined = [x for p in parts for x in getattr(p, name)]
            return [joined[i] for i in index]

        meta: dict[str, Any] = {}
        for p in parts:
            meta.update(p.meta)
        return cls(
            [variants[i] for i in index],
            list(first.rooms),
            cat("best_fitness"),
            cat("mean_fitness"),
            first.max_fitness,
            cat("success"),
            cat("first_success"),
            nested("best_karva"),
            nested("best_expression"),
            first.config_toml,
            meta,
        )

    # --- files --------------------------------------------------------------
    def save(self, directory: str | os.PathLike) -> list[Path]:
        """Write the results folder (see the module docstring) as one unit
        (:func:`~gepjax.experiments.safeio.replace_files`): the files are
        written beside and moved in, ``manifest.json`` last.  The best
        chromosomes of a sweep's result (its ``best_arrays`` attribute,
        variant label -> ``{"genes", "weights"}``) become
        ``best_<variant>.npz``, and stale ones of other variants are
        removed.

        Args:
            directory: the folder (created if missing).

        Returns:
            The paths written.
        """
        from gepjax.experiments.names import safe_name

        from .manifest import MANIFEST_NAME, manifest_bytes

        d = Path(directory)
        records = self._chromosome_records()
        texts = {
            "config.toml": self.config_toml,
            "history.csv": self.history_csv(),
            "summary.json": json.dumps(self.summary(), indent=2, allow_nan=False) + "\n",
            "success.md": self.success_table("md"),
            "success.csv": self.success_table("csv"),
            "best_chromosomes.json": json.dumps(
                {"variants": self.variants, "rooms": self.rooms, "runs": records}, indent=2, allow_nan=False
            )
            + "\n",
            "best_chromosomes.md": self._chromosomes_md(records),
            "run.json": json.dumps(jsonable(self.meta), indent=2, allow_nan=False) + "\n",
        }
        files = {name: text.encode("utf-8") for name, text in texts.items()}
        arrays = getattr(self, "best_arrays", None) or {}
        for label, arrs in arrays.items():
            files[f"best_{safe_name(label)}.npz"] = npz_bytes(arrs)
        stale = [p.name for p in d.glob("best_*.npz") if p.name not in files] if arrays else []
        files[MANIFEST_NAME] = manifest_bytes(files)
        return replace_files(d, files, remove=stale, last=MANIFEST_NAME)

    def history_csv(self) -> str:
        """``history.csv`` as text (floats written with ``repr``: exact)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(HISTORY_COLUMNS)
        V, R, N, G = self.best_fitness.shape
        b = self.best_fitness.tolist()
        m = self.mean_fitness.tolist()
        parts = [buf.getvalue()]
        for v in range(V):
            for r in range(R):
                # The labels go through the csv writer (quoted if they need
                # it); the numbers' fields never need quoting, so the rest of
                # each row is joined directly: a writerow per row would
                # dominate saving a sweep of many runs.
                head = io.StringIO()
                csv.writer(head, lineterminator="\n").writerow((self.variants[v], self.rooms[r], ""))
                pre = head.getvalue()[:-1]  # "variant,room," as the row writer quotes them
                parts.extend(
                    f"{pre}{n},{g},{bv!r},{mv!r}\n"
                    for n, (bn, mn) in enumerate(zip(b[v][r], m[v][r]))
                    for g, (bv, mv) in enumerate(zip(bn, mn))
                )
        return "".join(parts)

    def _chromosome_records(self) -> list[dict]:
        best = run_best(self.best_fitness)
        out = []
        for v, var in enumerate(self.variants):
            for r, room in enumerate(self.rooms):
                for n in range(self.n_runs):
                    out.append(
                        {
                            "variant": var,
                            "room": room,
                            "run": n,
                            "best_fitness": _finite_or_none(float(best[v, r, n])),
                            "karva": self.best_karva[v][r][n],
                            "expression": self.best_expression[v][r][n],
                        }
                    )
        return out

    def _chromosomes_md(self, records: list[dict]) -> str:
        lines = [
            "# Best chromosome of every run",
            "",
            "Karva notation (genes joined by ` | `) and the decoded network; "
            "gene 1 drives the left wheel, gene 2 the right (wallfollow).",
            "",
        ]
        key = None
        for rec in records:
            if (rec["variant"], rec["room"]) != key:
                key = (rec["variant"], rec["room"])
                lines += [f"## {rec['variant']} / {rec['room']}", ""]
            fit = "n/a" if rec["best_fitness"] is None else f"{rec['best_fitness']:g}"
            lines.append(f"- run {rec['run']}: best fitness {fit}")
            if rec["karva"]:
                lines.append(f"  - Karva: `{rec['karva']}`")
            if rec["expression"]:
                lines.append("  - network:")
                lines.append("")
                lines += ["    " + s for s in rec["expression"].splitlines()]
                lines.append("")
        return "\n".join(lines).rstrip() + "\n"

    @classmethod
    def load(cls, directory: str | os.PathLike) -> "SweepResult":
        """Read a results folder written by :meth:`save`, every file checked
        (:func:`gepjax.experiments.results.read_results`).

        Args:
            directory: the results folder.

        Returns:
            The :class:`SweepResult`.

        Raises:
            ResultsFolderError: the folder is missing, incomplete or
                inconsistent (one line naming the file and row).
        """
        from .reader import read_results

        return read_results(directory)


__all__ = ["HISTORY_COLUMNS", "TABLE_I_MAX", "SweepResult", "run_best", "success_from_history"]
