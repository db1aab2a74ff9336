"""The robot's report parts, called by the problem's ``figures`` hook after
every sweep with a report and by ``gepjax report``:

- :func:`robustness`: under sensor or motor noise, each run's final best is
  re-evaluated on :data:`ROBUSTNESS_TRIALS` fresh noise trials drawn from a
  stream of its own (:func:`robustness_key`, never the evolution's keys);
  ``robustness.csv``/``.md`` give the fraction of trials reaching the
  maximum beside the usual success.
- :func:`generalisation`: with ``test_rooms``, every run's best controller
  is evaluated there through :func:`gepjax.experiments.evaluate.evaluate`
  from the map's start and from ``test_starts`` random wall-adjacent
  starts; ``generalisation.csv`` (the evaluation's columns) and
  ``generalisation.md`` (mean and quartiles of coverage, the fraction fully
  covered).
"""

from __future__ import annotations

import functools
import pathlib
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from gepjax.errors import UserError
from gepjax.experiments._text import csv_text, md_table

from . import task as _task

# Fresh noise trials per run in the robustness table.
ROBUSTNESS_TRIALS = 100
# The robustness stream: fold_in(key(seed), ROBUSTNESS_STREAM), a branch the
# evolution never takes (its run r uses fold_in(key(seed), r)).
ROBUSTNESS_STREAM = 2**32 - 1

ROBUSTNESS_COLUMNS = (
    "variant",
    "room",
    "run",
    "evolved_success",
    "final_best",
    "trials",
    "trials_at_maximum",
    "fraction_at_maximum",
    "mean_trial_fitness",
)


# --- shared helpers ----------------------------------------------------------------


def is_wallfollow(result) -> bool:
    """Whether a :class:`~gepjax.experiments.results.SweepResult`'s config
    is the robot's (the default task)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(result.config_toml).get("task", "wallfollow") == "wallfollow"
    except tomllib.TOMLDecodeError:
        return False


def _noisy(cfg) -> bool:
    return cfg.sensor_noise > 0 or cfg.motor_noise > 0


def write(path: pathlib.Path, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically, its folder made if missing."""
    from gepjax.experiments.safeio import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, text)


def folder(directory, result=None):
    """The :class:`~gepjax.experiments.results.ResultsFolder` of
    ``directory`` (``result``: its results, when already read)."""
    from gepjax.experiments.results import ResultsFolder

    return ResultsFolder(directory, result=result)


# --- robustness under noise ----------------------------------------------------------


def robustness_key(seed: int, entry: int) -> jax.Array:
    """The robustness trials' key of room entry ``entry`` of a config with
    ``seed``: ``fold_in(fold_in(key(seed), ROBUSTNESS_STREAM), entry)``;
    run ``k``, trial ``t`` then draw from ``fold_in(fold_in(.., k), t)`` (as
    the training fitness folds individual and trial)."""
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(seed), ROBUSTNESS_STREAM), entry)


@functools.lru_cache(maxsize=None)
def _trials_fn(spec, steps: int, collision: str, room_fitness, trials: int):
    """``f(genes, weights, eval_params, task_params, key) -> (trials, runs)``
    fitness of decoded best chromosomes in noise trials (one compile per
    layout and static setting)."""
    from gepjax.genome import Population
    from gepjax.program import decode

    per_trial = _task.per_trial_fn(_task.controller_for(spec), steps, 1, collision, room_fitness)

    def f(genes, weights, ep, tp, key):
        progs = jax.vmap(decode, in_axes=(None, 0, None))(spec, Population(genes, weights), ep)
        return _task.trial_fitness(per_trial, progs, key, tp, trials)

    return jax.jit(f)


def trial_fitness(cfg, genes, weights, entry: int, trials: int = ROBUSTNESS_TRIALS, key=None) -> np.ndarray:
    """``(trials, runs)`` fitness of chromosomes in room entry ``entry`` of a
    scalar noisy config, each in ``trials`` fresh noise trials.

    Args:
        cfg: a scalar wallfollow config with sensor or motor noise.
        genes, weights: ``(runs, G, L)`` and ``(runs, G, A)`` chromosomes.
        entry: the index on the config's room axis.
        trials: noise trials per chromosome.
        key: the stream (default :func:`robustness_key` of ``cfg.seed``).

    Returns:
        The fitness of equation (8) (over the maximum for a joint entry).
    """
    from gepjax.experiments import build

    if not _noisy(cfg):
        raise UserError("sensor_noise", "robustness trials need sensor_noise or motor_noise > 0")
    entries = _task.room_entries(cfg)
    inst = _task.instances(cfg, entries)[entry]
    room_fitness = cfg.room_fitness if _task.joint(entries) else None
    fn = _trials_fn(cfg.spec(), _task.n_steps(cfg), cfg.collision, room_fitness, int(trials))
    key = robustness_key(cfg.seed, entry) if key is None else key
    return np.asarray(fn(jnp.asarray(genes), jnp.asarray(weights), build.eval_params_of(cfg), inst.params, key))


def robustness(result, directory, trials: int = ROBUSTNESS_TRIALS) -> list[pathlib.Path]:
    """``robustness.csv`` and ``robustness.md`` of a results folder's noisy
    variants (nothing when none has noise): every run's final best
    re-evaluated in ``trials`` fresh noise trials (:func:`robustness_key`).

    Args:
        result: the folder's :class:`~gepjax.experiments.results.SweepResult`.
        directory: the results folder (``config.toml``, ``best_*.npz``).
        trials: noise trials per run.

    Returns:
        The paths written.
    """
    from gepjax.experiments import build
    from gepjax.task import success_level

    if not is_wallfollow(result):
        return []
    d = pathlib.Path(directory)
    src = folder(d, result)
    rows, table = [], []
    for vi, label in enumerate(result.variants):
        cfg = src.variants.get(label)
        if cfg is None or not _noisy(cfg) or not src.has_arrays(label):
            continue
        arrs = src.arrays(label)
        task = build.build_task(cfg)
        insts = _task.instances(cfg)
        for ri, room in enumerate(result.rooms):
            fit = trial_fitness(cfg, arrs["genes"][ri], arrs["weights"][ri], ri, trials)  # (T, K)
            level = success_level(task, insts[ri].max_fitness)
            at_max = fit >= level
            for k in range(fit.shape[1]):
                rows.append(
                    (
                        label,
                        room,
                        k,
                        int(result.success[vi, ri, k]),
                        float(result.best_fitness[vi, ri, k, -1]),
                        trials,
                        int(at_max[:, k].sum()),
                        float(at_max[:, k].mean()),
                        float(fit[:, k].mean()),
                    )
                )
            frac = at_max.mean(axis=0)
            table.append(
                (
                    label,
                    room,
                    f"{int(result.success[vi, ri].sum())}/{result.n_runs}",
                    f"{100 * frac.mean():.1f}",
                    f"{100 * np.median(frac):.1f}",
                    f"{int(np.sum(frac == 1.0))}/{result.n_runs}",
                    f"{float(fit.mean()):.2f}",
                )
            )
    if not rows:
        return []
    head = [
        "variant",
        "room",
        "evolved successes",
        "trials at maximum, mean over runs (%)",
        "median over runs (%)",
        "runs with every trial at maximum",
        "mean trial fitness",
    ]
    md = [
        "# Robustness under noise",
        "",
        f"Each run's final best re-evaluated in {trials} fresh noise trials, drawn from a stream of their own "
        f"(fold_in(key(seed), {ROBUSTNESS_STREAM}), then room entry, run and trial), not the evolution's keys. "
        "A trial reaches the maximum when its fitness reaches the success level of the room (every wall-adjacent "
        "cell, no penalty). Evolved successes: the runs whose best reached it during evolution (success.md).",
        "",
        md_table(head, table),
    ]
    return [write(d / "robustness.csv", csv_text(ROBUSTNESS_COLUMNS, rows)), write(d / "robustness.md", "\n".join(md))]


# --- generalisation ------------------------------------------------------------------


def test_room_names(test_rooms: Sequence[str]) -> list[tuple[str, str]]:
    """``(room name, test set)`` of every room of ``test_rooms``: a set
    (``generated:100-149``, a folder) expands to its rooms, each named so
    that the name loads it (``generated:100``, ``folder/file.txt``); the
    test set is the ``test_rooms`` entry."""
    out = []
    for item in test_rooms:
        try:
            named = _task.named_rooms(item)
        except UserError as e:
            raise UserError("test_rooms", e.message) from None
        out += [(name, item) for name, _ in named]
    names = [n for n, _ in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError("test_rooms", f"the rooms {dup} appear more than once; list each test room once")
    return out


GENERALISATION_HEAD = [
    "variant",
    "trained in",
    "test set",
    "starts",
    "evaluations",
    "mean coverage",
    "Q1",
    "median",
    "Q3",
    "fully covered",
]


def coverage_rows(records, groups: dict[str, str]):
    """Summary rows of evaluation records: per (variant, training rooms, test
    set, start kind ``map``/``random``) the number of evaluations, the mean
    and quartiles of the coverage (wall-adjacent cells covered over the
    room's count) and the fraction fully covered."""
    acc: dict[tuple, list] = {}
    for rec in records:
        kind = "map" if rec["start"] == "map" else "random"
        cov = int(rec["covered"]) / int(rec["wall_adjacent"])
        acc.setdefault(
            (rec["variant"], rec["train_rooms"], groups.get(rec["test_room"], rec["test_room"]), kind), []
        ).append(cov)
    rows = []
    for (v, t, g, kind), cs in acc.items():
        c = np.asarray(cs)
        q1, med, q3 = np.percentile(c, [25, 50, 75])
        rows.append(
            (v, t, g, kind, len(c), float(c.mean()), float(q1), float(med), float(q3), float(np.mean(c >= 1.0)))
        )
    return rows


def format_rows(rows):
    return [
        (v, t, g, k, n, *(f"{x:.3f}" for x in (m, a, b, c)), f"{100 * f:.1f} %")
        for v, t, g, k, n, m, a, b, c, f in rows
    ]


def generalisation(result, directory) -> list[pathlib.Path]:
    """``generalisation.csv`` and ``generalisation.md`` of a results folder
    whose config sets ``test_rooms`` (nothing otherwise): every run's best
    controller evaluated there from the map's start and from ``test_starts``
    random starts (drawn from the config's seed, the same for every
    controller), through :func:`gepjax.experiments.evaluate.evaluate`.

    Args:
        result: the folder's :class:`~gepjax.experiments.results.SweepResult`.
        directory: the results folder.

    Returns:
        The paths written."""
    from gepjax.experiments.evaluate import CSV_COLUMNS, evaluate, load_controllers

    if not is_wallfollow(result):
        return []
    d = pathlib.Path(directory)
    src = folder(d, result)
    settings: dict[tuple, list[str]] = {}
    for label in result.variants:
        c = src.variants.get(label)
        if c is not None and c.test_rooms:
            settings.setdefault((c.test_rooms, c.test_starts, c.seed), []).append(label)
    if not settings:
        return []
    records = []
    groups: dict[str, str] = {}
    for (test_rooms, starts, seed), labels in settings.items():
        named = test_room_names(test_rooms)
        groups.update(dict(named))
        rooms = [n for n, _ in named]
        ctrls = [c for label in labels for c in load_controllers(src, variant=label, all=True)]
        evs = [evaluate(ctrls, rooms, start="map", seed=seed)]
        if starts > 0:
            evs.append(evaluate(ctrls, rooms, start="random", starts=starts, seed=seed))
        per = [len(e.records) // len(ctrls) for e in evs]
        for c in range(len(ctrls)):  # controller-major: its map start, then its random starts, room by room
            for e, n in zip(evs, per):
                records += e.records[c * n : (c + 1) * n]
    md = [
        "# Generalisation to held-out rooms",
        "",
        "Every run's best controller, evaluated in the test rooms (config `test_rooms`) from the map's start and "
        "from random wall-adjacent starts with random headings (config `test_starts` per room, drawn from the "
        "config's seed, the same for every controller). Coverage: wall-adjacent cells visited over the room's "
        "count (Table I); fully covered: all of them. Quartiles over runs, rooms and starts.",
        "",
        md_table(GENERALISATION_HEAD, format_rows(coverage_rows(records, groups)), "---|---|---|---|" + "---:|" * 6),
    ]
    return [
        write(d / "generalisation.csv", csv_text(CSV_COLUMNS, records)),
        write(d / "generalisation.md", "\n".join(md)),
    ]


__all__ = [
    "GENERALISATION_HEAD",
    "ROBUSTNESS_COLUMNS",
    "ROBUSTNESS_STREAM",
    "ROBUSTNESS_TRIALS",
    "coverage_rows",
    "format_rows",
    "generalisation",
    "is_wallfollow",
    "robustness",
    "robustness_key",
    "test_room_names",
    "trial_fitness",
    "write",
]
