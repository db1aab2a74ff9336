"""Evaluate evolved controllers anywhere: any rooms, any starts, one path.

``gepjax evaluate CONTROLLER [--room NAME_OR_MAP_FILE ...] [--steps N]
[--start map|random --starts K] [--seed S] [--out DIR]`` runs one controller
(a JSON export, or a results folder with ``--variant/--train-room/--run``,
default its best run) in every room given (built-in names, ``generated:N``
names or map files; default the room it was trained in), from the map's
start or from ``K`` random wall-adjacent start poses and headings drawn
from ``--seed``, prints per room and start the fitness (equation 8), the
wall-adjacent cells covered of the room's total, the collisions and the
wandering cells, and writes a trajectory PNG and an animated GIF per room.

``gepjax evaluate RESULTS_DIR --all --room ...`` evaluates every run's best
controller of a sweep on the rooms, in one jitted call per genome layout,
and writes ``generalisation.csv`` (columns :data:`CSV_COLUMNS`) and
``generalisation.png``, a heat map of the share of rollouts that reach the
test room's maximum (Table I), with the mean share of its wall-adjacent cells
covered, per variant and training room
against test room.

:func:`evaluate` is the library entry point and the only evaluation path;
the robot's rollouts come from the problem's ``evaluate`` hook
(``gepjax.problems.wallfollow.controllers``): rooms of different sizes are
padded to one shape, so one compile serves them all.

Examples:
    >>> from gepjax.experiments.export import Controller, example_document
    >>> ev = evaluate(Controller(example_document()), ["env1"], steps=20)
    >>> [(r["test_room"], r["start"], r["wall_adjacent"]) for r in ev.records]
    [('env1', 'map', 72)]
"""

from __future__ import annotations

import os
import pathlib
from typing import Any, Sequence

import numpy as np

from gepjax import _checks
from gepjax.errors import UserError
from gepjax.experiments._text import csv_text, md_table
from gepjax.experiments.export import Controller, load_controller
from gepjax.experiments.results import ResultsFolder
from gepjax.experiments.safeio import atomic_path, atomic_write_text, check_writable_folder, special_kind

# Seeds are uint32, as a config's seed.
SEED_MAX = 2**32 - 1

CSV_COLUMNS = (
    "variant",
    "train_rooms",
    "run",
    "test_room",
    "start",
    "fitness",
    "max_fitness",
    "normalised_fitness",
    "covered",
    "wall_adjacent",
    "collisions",
    "wandering",
)


def load_controllers(
    source, *, variant: str | None = None, train_room: str | None = None, run: int | None = None, all: bool = False
) -> list[Controller]:
    """Controllers from a JSON export or a results folder.

    Args:
        source: a ``.json`` controller file, a results folder (or its
            :class:`~gepjax.experiments.results.ResultsFolder`), a
            :class:`~gepjax.experiments.export.Controller` or a list of them.
        variant, train_room, run: with a results folder, pick the run (unset:
            the best, as ``gepjax export`` picks); with ``all``, restrict the
            set.
        all: every run's best controller of the results folder.

    Returns:
        The controllers, in (variant, room, run) order.
    """
    if isinstance(source, Controller):
        return [source]
    if isinstance(source, (list, tuple)):
        return [c for s in source for c in load_controllers(s)]
    if isinstance(source, ResultsFolder):
        return _folder_controllers(source, variant, train_room, run, all)
    p = pathlib.Path(source)
    kind = special_kind(p)
    if kind:
        raise UserError("controller", f"{p} is {kind}; give a controller .json file or a results folder")
    if p.is_file():
        if all or variant is not None or train_room is not None or run is not None:
            raise UserError(
                "controller",
                f"{p} is a controller file; --all, --variant, --train-room and --run select runs of a results folder",
            )
        return [load_controller(p)]
    if not p.exists():
        raise UserError("controller", f"{p}: no such file or results folder")
    return _folder_controllers(ResultsFolder(p, need_export=True), variant, train_room, run, all)


def _folder_controllers(folder: ResultsFolder, variant, train_room, run, all: bool) -> list[Controller]:
    p = folder.dir
    folder.export_hook()
    if not all:
        return [Controller(folder.document(*folder.select(variant, train_room, run)), source=str(p))]
    res = folder.result
    out = []
    for v, label in enumerate(res.variants):
        if variant is not None and label != variant:
            continue
        arrays = folder.arrays(label)
        for r, room in enumerate(res.rooms):
            if train_room is not None and room != train_room:
                continue
            for k in range(res.n_runs):
                if run is not None and k != run:
                    continue
                out.append(Controller(folder.document(v, r, k, arrays), source=f"{p}: {label}/{room}/run {k}"))
    if not out:
        raise UserError("variant", f"no run of {p} matches variant={variant!r}, train_room={train_room!r}, run={run!r}")
    return out


class Evaluation:
    """What :func:`evaluate` measured.

    Attributes:
        controllers: the controllers, in order.
        rollouts: the problem's rollouts (the robot:
            ``gepjax.problems.wallfollow.controllers.Rollouts``, arrays
            ``(controllers, rooms, starts)``, trajectories when asked for).
        records: one dict per (controller, test room, start) with the
            :data:`CSV_COLUMNS`.
        backend: the problem's evaluation module (pictures).
    """

    def __init__(self, controllers, rollouts, backend, start: str):
        self.controllers = list(controllers)
        self.rollouts = rollouts
        self.backend = backend
        self.start = start
        ro = rollouts
        self.records: list[dict[str, Any]] = []
        for c, ctrl in enumerate(self.controllers):
            prov = ctrl.provenance
            for r, (room, name) in enumerate(zip(ro.rooms, ro.room_names)):
                for k in range(ro.fitness.shape[2]):
                    f, m = float(ro.fitness[c, r, k]), float(ro.max_fitness[r])
                    self.records.append(
                        {
                            "variant": prov.get("variant", ""),
                            "train_rooms": "+".join(ctrl.train_rooms),
                            "run": prov.get("run", ""),
                            "test_room": name,
                            "start": "map" if start == "map" else f"random:{k}",
                            "fitness": f,
                            "max_fitness": m,
                            "normalised_fitness": f / m if m else float("nan"),
                            "covered": int(ro.covered[c, r, k]),
                            "wall_adjacent": int(room.wall_adjacent_count),
                            "collisions": int(ro.collisions[c, r, k]),
                            "wandering": int(ro.wandering[c, r, k]),
                        }
                    )

    # --- text -------------------------------------------------------------------
    def lines(self) -> list[str]:
        """One line per controller, room and start."""
        out = []
        for i, rec in enumerate(self.records):
            label = self.controllers[i // (len(self.records) // len(self.controllers))].label
            out.append(
                f"{label} in {rec['test_room']} ({rec['start']} start): fitness {rec['fitness']:g} "
                f"(equation 8), covered {rec['covered']} of {rec['wall_adjacent']} wall-adjacent cells, "
                f"collisions {rec['collisions']}, wandering {rec['wandering']}"
            )
        return out

    def csv(self) -> str:
        """The records as CSV text (:data:`CSV_COLUMNS`)."""
        return csv_text(CSV_COLUMNS, self.records)

    def summary(self, measure: str = "normalised") -> tuple[list[tuple[str, str]], list[str], np.ndarray]:
        """``(rows, test_rooms, mean)``: rows are (variant, train rooms),
        ``mean`` ``(rows, test rooms)`` the mean over runs and starts of
        ``measure``: ``"normalised"`` fitness / the room's maximum,
        ``"reached"`` 1 where the fitness reaches the maximum (within
        ``gepjax.task.SUCCESS_TOL``), ``"covered"`` the share of the room's
        wall-adjacent cells visited."""
        from gepjax.task import SUCCESS_TOL

        value = {
            "normalised": lambda r: r["normalised_fitness"],
            "reached": lambda r: float(r["fitness"] >= r["max_fitness"] - SUCCESS_TOL),
            "covered": lambda r: r["covered"] / r["wall_adjacent"] if r["wall_adjacent"] else float("nan"),
        }[measure]
        rows, cols = [], []
        for rec in self.records:
            key = (rec["variant"], rec["train_rooms"])
            if key not in rows:
                rows.append(key)
            if rec["test_room"] not in cols:
                cols.append(rec["test_room"])
        acc = np.zeros((len(rows), len(cols)))
        n = np.zeros_like(acc)
        for rec in self.records:
            i, j = rows.index((rec["variant"], rec["train_rooms"])), cols.index(rec["test_room"])
            acc[i, j] += value(rec)
            n[i, j] += 1
        return rows, cols, acc / np.maximum(n, 1)

    def table(self) -> str:
        """The mean normalised fitness per (variant, train rooms) and test
        room, as Markdown."""
        rows, cols, mean = self.summary()
        _, _, reached = self.summary("reached")
        _, _, covered = self.summary("covered")
        head = [
            "variant",
            "trained in",
            *(f"{c}: {what}" for c in cols for what in ("reached", "covered", "fitness / max")),
        ]
        body = [
            (
                v,
                t,
                *(
                    x
                    for j in range(len(cols))
                    for x in (f"{reached[i, j]:.2f}", f"{covered[i, j]:.2f}", f"{mean[i, j]:.3f}")
                ),
            )
            for i, (v, t) in enumerate(rows)
        ]
        return (
            md_table(head, body, "---|---|" + "---:|---:|---:|" * len(cols))
            + "\nMeans over runs and starts: reached = share of rollouts reaching "
            "the test room's maximum; covered = share of its wall-adjacent cells visited; fitness / max = "
            "equation 8 over the room's maximum (penalties make it negative)\n"
        )

    # --- files ------------------------------------------------------------------
    def write_csv(self, path) -> pathlib.Path:
        pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_text(path, self.csv())

    def heatmap(self, path) -> pathlib.Path:
        """A heat map PNG: the share of rollouts that reach the test room's
        maximum (colour), with the mean share of wall-adjacent cells covered
        (text)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        rows, cols, reached = self.summary("reached")
        _, _, covered = self.summary("covered")
        fig = Figure(figsize=(3.2 + 1.1 * len(cols), 1.4 + 0.45 * len(rows)), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        im = ax.imshow(reached, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
        for i in range(len(rows)):
            for j in range(len(cols)):
                ax.text(
                    j,
                    i,
                    f"{reached[i, j]:.2f}\n(cov {covered[i, j]:.2f})",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if reached[i, j] > 0.6 else "white",
                )
        ax.set_xticks(range(len(cols)), [pathlib.PurePath(c).name for c in cols], rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(rows)), [f"{v} ({t})" for v, t in rows], fontsize=8)
        ax.set_xlabel("test room")
        ax.set_ylabel("variant (trained in)")
        ax.set_title(
            "share of rollouts reaching the room's maximum\n(mean share of wall-adjacent cells covered)", fontsize=8
        )
        fig.colorbar(im, ax=ax, shrink=0.9, label="reached the maximum")
        p = pathlib.Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=110)
        return p

    def pictures(self, directory, index: int = 0, gif: bool = True, overwrite: bool = False) -> list[pathlib.Path]:
        """The problem's pictures of controller ``index`` (the robot: a
        trajectory PNG and an animated GIF per room); needs
        ``evaluate(..., trajectories=True)``.  A file that exists is
        refused (:class:`UserError`) unless ``overwrite``."""
        return self.backend.pictures(
            self.rollouts,
            directory,
            [c.label for c in self.controllers],
            index,
            gif=gif,
            stems=[c.slug for c in self.controllers],
            overwrite=overwrite,
        )


def evaluate(
    controllers,
    rooms: Sequence | None = None,
    *,
    steps: int | None = None,
    start: str = "map",
    starts: int = 1,
    seed: int = 0,
    trajectories: bool = False,
) -> Evaluation:
    """Evaluate controllers in rooms: the one evaluation path.

    Args:
        controllers: a :class:`~gepjax.experiments.export.Controller`, a
            list of them, a controller file or a results folder (its best run).
        rooms: built-in names, ``generated:N`` names, map files or room
            objects (default: the rooms the controllers were trained in,
            each once); a room given twice is refused.
        steps: simulator steps (default: the controllers' own).
        start: ``"map"`` (the map's start marker) or ``"random"``.
        starts: random start poses per room (deterministic from ``seed``).
        seed: the random starts' (and any noise's) seed.
        trajectories: keep every step's pose (for pictures).

    Returns:
        An :class:`Evaluation`.

    Raises:
        UserError: a controller whose problem has no ``evaluate`` hook,
            controllers of different problems, a bad room, start or steps.
    """
    ctrls = load_controllers(controllers) if not isinstance(controllers, Controller) else [controllers]
    if not ctrls:
        raise UserError("controller", "give at least one controller")
    tasks = sorted({c.task for c in ctrls})
    if len(tasks) > 1:
        raise UserError("controller", f"controllers of one problem at a time, got {tasks}")
    from gepjax.task import make_problem

    problem = make_problem(tasks[0])
    hook = problem.hook("evaluate")
    if hook is None:
        raise UserError(
            "task",
            f"task {tasks[0]!r} has no evaluate hook: only controllers of a problem that declares "
            "one (wallfollow) can be evaluated",
        )
    backend = hook()
    if rooms is None and hasattr(backend, "training_rooms"):
        rooms = backend.training_rooms(ctrls)
    elif rooms is None:
        rooms = []
        for c in ctrls:
            rooms += [r for r in c.train_rooms if r not in rooms]
    if isinstance(rooms, (str, os.PathLike)):
        rooms = [rooms]
    rooms = [str(r) if isinstance(r, os.PathLike) else r for r in rooms]
    if steps is not None:
        steps = _checks.integer("steps", steps, 1)
    starts = _checks.integer("starts", starts, 1)
    seed = _checks.integer("seed", seed, 0, SEED_MAX)
    ro = backend.rollouts(ctrls, rooms, steps=steps, start=start, starts=starts, seed=seed, trajectory=trajectories)
    return Evaluation(ctrls, ro, backend, start)


# --- command line -------------------------------------------------------------------


def _default_out(source: pathlib.Path, all: bool) -> pathlib.Path:
    if source.is_dir():
        return source / ("generalisation" if all else "evaluation")
    return source.with_name(source.stem + "_evaluation")


def _refuse_existing(paths, overwrite: bool) -> None:
    if not overwrite:
        for p in paths:
            if os.path.lexists(p):
                raise UserError(
                    str(p), "exists (an earlier evaluate's output): pass --overwrite to replace it, or another --out"
                )


def _refuse_earlier_outputs(out: pathlib.Path, ctrls, rooms, args) -> None:
    """Refuse, before the minutes of evaluation, a folder that holds the
    files this command would write (the pictures are checked again before
    they are drawn, for rooms a name such as ``generated:0-3`` expands)."""
    if args.all:
        _refuse_existing([out / "generalisation.csv", out / "generalisation.png"], args.overwrite)
        return
    from gepjax.task import make_problem

    hook = make_problem(ctrls[0].task).hook("evaluate")
    backend = hook() if hook is not None else None
    if backend is None or not hasattr(backend, "picture_paths"):
        return
    names = (
        rooms
        if rooms is not None
        else (backend.training_rooms(ctrls) if hasattr(backend, "training_rooms") else ctrls[0].train_rooms)
    )
    _refuse_existing(
        backend.picture_paths(out, ctrls[0].slug, [str(r) for r in names], gif=not args.no_gif), args.overwrite
    )


def _cmd_evaluate(args) -> int:
    src = pathlib.Path(args.controller)
    if args.out is not None and (args.out == "" or os.path.lexists(args.out)):  # a file, a device or '' refused
        check_writable_folder(args.out, "--out")  # before the minutes of evaluation
    ctrls = load_controllers(src, variant=args.variant, train_room=args.train_room, run=args.run, all=args.all)
    if args.out is not None and not args.out.strip():
        raise UserError("--out", "is empty; give a folder name, or leave --out out for its default")
    out = check_writable_folder(args.out if args.out is not None else _default_out(src, args.all), "--out")
    rooms = args.room or None
    if args.starts is not None and args.start == "map" and args.starts != 1:
        raise UserError("starts", "the map's start is one pose: --starts K needs --start random")
    starts = args.starts if args.starts is not None else (1 if args.start == "map" else 4)
    _refuse_earlier_outputs(out, ctrls, rooms, args)
    from gepjax.experiments import status

    with status.waiting(
        f"evaluating {len(ctrls)} controller(s): compiling and running the rollouts ...",
        repeat="evaluating: compiling and running the rollouts ...",
        delay=1.0,
    ):
        ev = evaluate(
            ctrls, rooms, steps=args.steps, start=args.start, starts=starts, seed=args.seed, trajectories=not args.all
        )
    if args.all:
        print(ev.table())
        _refuse_existing([out / "generalisation.csv", out / "generalisation.png"], args.overwrite)
        print(ev.write_csv(out / "generalisation.csv"))
        print(ev.heatmap(out / "generalisation.png"))
        return 0
    for line in ev.lines():
        print(line)
    with status.waiting(f"drawing the trajectories into {out}/ ...", delay=1.0):
        pictures = ev.pictures(out, 0, gif=not args.no_gif, overwrite=args.overwrite)
    for p in pictures:
        print(p)
    return 0


def _seed(text: str) -> int:
    """An argparse type: a seed in ``[0, SEED_MAX]``."""
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, {SEED_MAX}], got {text!r}") from None
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, {SEED_MAX}], got {v}")
    return v


def add_cli(subparsers) -> None:
    """Add ``gepjax evaluate`` to the command line."""
    p = subparsers.add_parser("evaluate", help="run evolved controllers in any rooms, from the map's or random starts")
    p.add_argument("controller", help="a controller .json (gepjax export) or a results folder")
    p.add_argument(
        "--room",
        action="extend",
        nargs="+",
        default=None,
        metavar="NAME_OR_MAP_FILE",
        help="test rooms: env1, env2, generated:N or map files (default: the training room)",
    )
    p.add_argument("--steps", type=int, default=None, help="simulator steps (default: the controller's seconds / dt)")
    p.add_argument(
        "--start",
        choices=("map", "random"),
        default="map",
        help="the map's start (default) or random wall-adjacent start poses",
    )
    p.add_argument("--starts", type=int, default=None, help="random starts per room (default 4 with --start random)")
    p.add_argument("--seed", type=_seed, default=0, help=f"seed of the random starts, 0 .. {SEED_MAX} (default 0)")
    p.add_argument("--out", default=None, help="folder for pictures / generalisation.csv (default beside the input)")
    p.add_argument("--variant", default=None, help="results folder: the variant (default: the best run's)")
    p.add_argument("--train-room", default=None, help="results folder: the training room (default: the best run's)")
    p.add_argument("--run", type=int, default=None, help="results folder: the run (default: the best)")
    p.add_argument(
        "--all",
        action="store_true",
        help="results folder: every run's best controller; writes generalisation.csv and a heat map",
    )
    p.add_argument("--no-gif", action="store_true", help="skip the animated GIFs")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the outputs of an earlier evaluate in --out; without it a file that exists is "
        "refused before anything is evaluated (outputs are named trajectory_<controller>_<room>, a map "
        "file's room by its stem)",
    )
    p.set_defaults(
        fn=_cmd_evaluate, cpu_devices=None, coordinator=None, num_processes=None, process_id=None, compile_cache=None
    )


__all__ = ["CSV_COLUMNS", "Evaluation", "add_cli", "evaluate", "load_controllers"]
