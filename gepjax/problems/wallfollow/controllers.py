"""The robot's side of exported controllers: what an export records about the
simulator, and rollouts of any controller in any room.

- :func:`export_fields`: the inputs (the 8 readings in the simulator's order
  F, FL, L, BL, B, BR, R, FR, metres from the robot's perimeter, Table II),
  the outputs (wheel speeds in m/s, gene 1 left, section IV-C) and every
  simulator field the problem declares, so a controller file says how it
  was evaluated.
- :func:`rollouts`: many controllers in many rooms (built-in names, map
  files, ``Room`` objects; padded to one shape so one compile serves them
  all) from the map's start or from random wall-adjacent start poses, in one
  jitted call per genome layout; fitness by equation (8).
- :func:`pictures`: a trajectory PNG and an animated GIF per room.
"""

from __future__ import annotations

import functools
import math
import os
import pathlib
import zlib
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from gepjax.errors import UserError
from gepjax.experiments._text import jsonable

from . import task as _task

START_MODES = ("map", "random")
# Robot-steps one evaluation call may run (controllers x rooms x starts x
# steps): a mistyped --starts (1e8) would otherwise look like a hung command.
MAX_ROBOT_STEPS = 10**10


def export_fields(cfg, room: str | None = None) -> dict:
    """What a controller file records about the robot (the ``export`` hook).

    Args:
        cfg: a scalar wallfollow config.
        room: the results' room-axis entry the controller was trained on
            (``env1``, or a joint set ``env1+env2``).

    Returns:
        ``{"inputs", "input_range", "outputs", "output_units", "simulator",
        "train_rooms"}``; ``simulator`` holds every field of the problem
        (dt, seconds, wheel_distance, max_wheel_speed, sensor_hz,
        sensor_schedule, collision, noise, penalties, ...) plus the robot's
        radius, the sensor names, angles and range and the steps per
        evaluation; ``train_rooms`` the room selectors of ``room``.
    """
    from sims.wallfollow import SENSOR_NAMES
    from sims.wallfollow.robot import DEFAULTS

    from . import FIELDS

    sim = {f.name: jsonable(getattr(cfg, f.name)) for f in FIELDS}
    rng = DEFAULTS["sensor_range"]
    sim.update(
        n_steps=_task.n_steps(cfg),
        radius=DEFAULTS["radius"],
        sensors=list(SENSOR_NAMES),
        sensor_angles_deg=[45.0 * k for k in range(len(SENSOR_NAMES))],
        sensor_angles="counter-clockwise from the heading, on the perimeter",
        sensor_range=rng,
        sensor_range_from="perimeter",
        units={"length": "m", "time": "s", "angle": "deg", "wheel_speed": "m/s"},
        max_wheel_speed_note="outputs are raw wheel speeds in m/s; the caller clips them to max_wheel_speed "
        "(none: no clip, as in the paper)",
    )
    out = {
        "inputs": list(SENSOR_NAMES),
        "input_range": [0.0, float(rng)],
        "outputs": ["v_left", "v_right"],
        "output_units": "m/s",
        "simulator": sim,
    }
    if room is not None:
        out["train_rooms"] = str(room).split(_task.JOIN) if _task.JOIN in str(room) else [str(room)]
    return out


# --- rooms and starts ------------------------------------------------------------


def start_poses(room, start: str = "map", starts: int = 1, seed: int = 0) -> np.ndarray:
    """``(K, 3)`` start poses ``x, y, theta`` in ``room``.

    Args:
        room: a ``sims.wallfollow.Room``.
        start: ``"map"`` (the map's start marker, ``K = 1``) or ``"random"``
            (the centres of uniformly drawn wall-adjacent cells, headings
            uniform in ``[-pi, pi)``).
        starts: ``K``.
        seed: start ``k`` depends only on ``seed``, the room's map and
            ``k``, so ``K`` starts are the first ``K`` of any larger set.

    Examples:
        >>> from sims.wallfollow import load_room
        >>> start_poses(load_room("env1"), "random", 3, seed=1).shape
        (3, 3)
    """
    if start not in START_MODES:
        raise UserError("start", f"must be one of {START_MODES}, got {start!r}")
    if not isinstance(starts, (int, np.integer)) or starts < 1:
        raise UserError("starts", f"must be an integer >= 1, got {starts!r}")
    if start == "map":
        if starts != 1:
            raise UserError("starts", f"the map's start is one pose; {starts} starts need start = 'random'")
        return np.asarray(room.start, np.float64)[None]
    digest = zlib.crc32(np.packbits(room.free).tobytes() + repr(room.shape).encode())
    cells = np.argwhere(room.wall_adjacent)
    out = []
    for k in range(starts):  # start k depends on (seed, map, k) only: K starts extend K - 1
        rng = np.random.default_rng([int(seed), digest, k])
        row, col = cells[rng.integers(len(cells))]
        out.append((col + 0.5, room.shape[0] - 1 - row + 0.5, rng.uniform(-math.pi, math.pi)))
    return np.asarray(out, np.float64)


# --- rollouts ------------------------------------------------------------------


class Rollouts(NamedTuple):
    """Rollouts of ``C`` controllers in ``R`` rooms from ``K`` starts each.

    ``rooms``: the ``Room`` objects; ``room_names``; ``max_fitness`` ``(R,)``
    (Table I: each room's wall-adjacent cells); ``poses`` ``(R, K, 3)``;
    ``fitness`` ``(C, R, K)`` (equation 8), ``covered``, ``collisions``,
    ``wandering`` int ``(C, R, K)``; ``trajectory`` ``(C, R, K, n + 1, 3)``
    or None."""

    rooms: list
    room_names: list
    max_fitness: np.ndarray
    poses: np.ndarray
    fitness: np.ndarray
    covered: np.ndarray
    collisions: np.ndarray
    wandering: np.ndarray
    trajectory: np.ndarray | None


def _sim_params(sim: dict):
    from sims.wallfollow import SimParamsError, sim_params
    from sims.wallfollow.robot import DEFAULTS

    keys = [k for k in DEFAULTS if k in sim]
    values = {k: sim[k] for k in keys}
    if values.get("max_wheel_speed", 0.0) is None:
        values["max_wheel_speed"] = math.inf
    try:
        return sim_params(**values)
    except SimParamsError as e:
        raise UserError("simulator", str(e)) from None


def _mask(sim: dict, steps: int) -> np.ndarray:
    from sims.wallfollow.schedule import sensor_schedule

    try:
        mask = sensor_schedule(
            steps, float(sim.get("dt", 0.05)), sim.get("sensor_hz", "every_step"), sim.get("sensor_schedule", "simbad")
        )
    except ValueError as e:
        raise UserError("sensor_hz", str(e)) from None
    return np.concatenate([mask, [True]]).astype(bool)


@functools.lru_cache(maxsize=None)
def _batched(spec, n_steps: int, collision: str, trajectory: bool, noisy: bool):
    """One compiled function per genome layout and static setting: vmapped
    over controllers (decoded once each), rooms and starts."""
    from gepjax.genome import Population
    from gepjax.program import decode
    from sims.wallfollow import rollout

    controller = _task.controller_for(spec)

    def one(prog, sim, mask, room, pose, key):
        res = rollout(
            controller,
            prog,
            room._replace(start=pose),
            sim,
            n_steps,
            trajectory=trajectory,
            sensor_mask=mask,
            key=key if noisy else None,
            collision=collision,
        )
        return res.fitness, res.covered, res.collisions, res.wandering, res.trajectory

    def per_controller(genes, weights, ep, sim, mask, rooms, poses, keys):
        prog = decode(spec, Population(genes, weights), ep)
        over_starts = jax.vmap(one, in_axes=(None, None, None, None, 0, 0))
        return jax.vmap(over_starts, in_axes=(None, None, None, 0, 0, 0))(prog, sim, mask, rooms, poses, keys)

    return jax.jit(jax.vmap(per_controller, in_axes=(0, 0, 0, 0, 0, None, None, 0)))


def training_rooms(controllers: Sequence) -> list[str]:
    """The controllers' training rooms, each once: a generated set is taken
    seed by seed, so that a room of two sets (``generated:0-3`` and
    ``generated:0-3+generated:4-7``) is evaluated once; ``evaluate``'s
    default rooms."""
    from sims.wallfollow import SimError
    from sims.wallfollow.roomnames import GENERATED_PREFIX, parse_generated

    out: dict[str, None] = {}  # ordered, each name once
    for c in controllers:
        for r in c.train_rooms:
            try:
                seeds = parse_generated(r) if r.startswith(GENERATED_PREFIX) else None
            except SimError:  # named_rooms reports it, naming the field
                seeds = None
            out.update(dict.fromkeys([r] if seeds is None else [f"{GENERATED_PREFIX}{s}" for s in seeds]))
    return list(out)


def _refuse_repeats(named) -> None:
    """Refuse a room given twice (``--room env1 env1``, or ``generated:2``
    beside ``generated:0-3``), as a sweep's ``rooms`` and ``test_rooms`` do:
    its records would be counted twice in every mean."""
    seen, repeated = set(), []
    for name, _ in named:
        if name in seen and name not in repeated:
            repeated.append(name)
        seen.add(name)
    if repeated:
        raise UserError("room", f"the rooms {repeated} are given more than once; list each room once")


def rollouts(
    controllers: Sequence,
    rooms,
    *,
    steps: int | None = None,
    start: str = "map",
    starts: int = 1,
    seed: int = 0,
    trajectory: bool = False,
) -> Rollouts:
    """Roll every controller out in every room from every start.

    Args:
        controllers: :class:`gepjax.experiments.export.Controller` objects
            (anything with ``spec()``, ``individual()``, ``eval_params()``
            and ``simulator``).
        rooms: built-in names, ``generated:N`` names, map files or ``Room``
            objects; padded to one shape (``stack_rooms``).
        steps: simulator steps (default: each controller's own,
            ``seconds / dt`` of its config).
        start, starts, seed: see :func:`start_poses`.
        trajectory: also return the poses of every step.

    Returns:
        :class:`Rollouts`.  Controllers sharing a genome layout (and steps
        and collision rule) run in one jitted call; noise levels of a
        controller's simulator apply, drawn from ``seed``.
    """
    from sims.wallfollow import stack_rooms

    named = _task.named_rooms(list(rooms), "room")
    _refuse_repeats(named)
    names, room_objs = [n.name for n in named], [n.room for n in named]
    _check_size(controllers, room_objs, steps, starts, trajectory)
    poses = np.stack([start_poses(r, start, starts, seed) for r in room_objs])  # (R, K, 3)
    grid = (max(r.shape[0] for r in room_objs), max(r.shape[1] for r in room_objs))
    stacked = stack_rooms(room_objs, None, grid)
    C, R, K = len(controllers), len(room_objs), poses.shape[1]
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(controllers):
        sim = c.simulator
        n = int(steps) if steps is not None else int(sim.get("n_steps") or round(sim["seconds"] / sim["dt"]))
        if n < 1:
            raise UserError("steps", f"must be >= 1, got {n}")
        noisy = float(sim.get("sensor_noise", 0.0)) > 0 or float(sim.get("motor_noise", 0.0)) > 0
        groups.setdefault((c.spec(), n, sim.get("collision", "swept"), noisy), []).append(i)
    fit = np.zeros((C, R, K))
    cov, col, wan = (np.zeros((C, R, K), np.int64) for _ in range(3))
    traj = {}
    base = jax.random.PRNGKey(int(seed))
    for (spec, n, collision, noisy), idx in groups.items():
        inds = [controllers[i].individual() for i in idx]
        genes = jnp.asarray(np.stack([np.asarray(p.genes) for p in inds]))
        weights = jnp.asarray(np.stack([np.asarray(p.weights) for p in inds]))
        eps = jax.tree.map(lambda *a: jnp.stack(a), *[controllers[i].eval_params() for i in idx])
        sims = jax.tree.map(lambda *a: jnp.stack(a), *[_sim_params(controllers[i].simulator) for i in idx])
        masks = jnp.asarray(np.stack([_mask(controllers[i].simulator, n) for i in idx]))
        keys = jax.vmap(
            lambda c: jax.vmap(
                lambda r: jax.vmap(lambda k: jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(base, c), r), k))(
                    jnp.arange(K)
                )
            )(jnp.arange(R))
        )(jnp.asarray(idx, jnp.int32))
        f, cv, cl, wd, tr = _batched(spec, n, collision, trajectory, noisy)(
            genes, weights, eps, sims, masks, stacked, jnp.asarray(poses, jnp.float32), keys
        )
        fit[idx], cov[idx], col[idx], wan[idx] = np.asarray(f), np.asarray(cv), np.asarray(cl), np.asarray(wd)
        if trajectory:
            for j, i in enumerate(idx):
                traj[i] = np.asarray(tr[j])
    trajectories = None
    if trajectory:
        n_max = max(t.shape[-2] for t in traj.values())
        trajectories = np.full((C, R, K, n_max, 3), np.nan)
        for i, t in traj.items():
            trajectories[i, :, :, : t.shape[-2]] = t
    return Rollouts(
        room_objs,
        names,
        np.array([r.max_fitness for r in room_objs], np.float64),
        poses,
        fit,
        cov,
        col,
        wan,
        trajectories,
    )


def _check_size(controllers, rooms, steps, starts: int, trajectory: bool) -> None:
    """Refuse, before any start is drawn, an evaluation longer than a
    config may ask (``MAX_STEPS``), over :data:`MAX_ROBOT_STEPS`, or whose
    trajectories would not fit in memory (float32 on the device, float64 on
    the host)."""
    from gepjax.experiments.limits import host_memory

    from . import MAX_STEPS

    n = max(
        int(steps)
        if steps is not None
        else int(c.simulator.get("n_steps") or round(c.simulator["seconds"] / c.simulator["dt"]))
        for c in controllers
    )
    if n > MAX_STEPS:
        raise UserError("steps", f"must be <= {MAX_STEPS} per rollout (as a config's seconds / dt), got {n}")
    robots = len(controllers) * len(rooms) * int(starts)
    if robots * n > MAX_ROBOT_STEPS:
        raise UserError(
            "starts",
            f"{len(controllers)} controller(s) x {len(rooms)} room(s) x {starts} start(s) x "
            f"{n} steps is {robots * n:.3g} robot-steps, more than {MAX_ROBOT_STEPS:.0e}; "
            "lower --starts or --steps",
        )
    cells = max(r.shape[0] * r.shape[1] for r in rooms)
    need = robots * ((n + 1) * 3 * (4 + 8) * trajectory + cells // 8 + 64)
    have = host_memory()
    if have and need > have:
        raise UserError(
            "starts",
            f"the rollouts need at least {need / 1e9:.1f} GB ({robots} robots x {n} steps"
            f"{', trajectories kept' if trajectory else ''}), more than the {have / 1e9:.1f} GB of "
            "this machine's memory; lower --starts or --steps",
        )


# --- pictures --------------------------------------------------------------------


# A picture's file stem stays well under the usual 255-byte limit on a file
# name, leaving room for the suffix and the temporary name of an atomic write.
MAX_STEM_BYTES = 200


def _hash6(text: str) -> str:
    import hashlib

    return hashlib.sha1(text.encode()).hexdigest()[:6]


def picture_stems(controller_stem: str, room_names: Sequence[str]) -> list[str]:
    """The file stems ``trajectory_<controller>_<room>`` of :func:`pictures`,
    one per room.

    A map file is named by its stem (``my-room`` for ``maps/my-room.txt``),
    with a short hash of its path only when two rooms share a stem; a stem
    over :data:`MAX_STEM_BYTES` bytes is cut and ends in a hash of the whole.
    """
    from gepjax.experiments.names import safe_name

    def room_stem(name: str) -> str:
        path = pathlib.PurePath(str(name).replace("\\", "/"))
        is_map = "/" in str(name) or "\\" in str(name) or bool(path.suffix)
        return safe_name(path.stem if is_map else str(name))

    rooms = [room_stem(n) for n in room_names]
    shared = {r for r in rooms if rooms.count(r) > 1}
    out = []
    for name, r in zip(room_names, rooms):
        stem = f"trajectory_{controller_stem}_{r}" + (f"_{_hash6(str(name))}" if r in shared else "")
        if len(stem.encode()) > MAX_STEM_BYTES:
            stem = stem.encode()[: MAX_STEM_BYTES - 7].decode(errors="ignore") + "_" + _hash6(stem)
        out.append(stem)
    return out


def picture_paths(directory, controller_stem: str, room_names: Sequence[str], gif: bool = True) -> list[pathlib.Path]:
    """The files :func:`pictures` writes, in order."""
    d = pathlib.Path(directory)
    return [
        d / f"{s}{ext}"
        for s in picture_stems(controller_stem, room_names)
        for ext in ((".png", ".gif") if gif else (".png",))
    ]


def pictures(
    result: Rollouts,
    directory,
    labels: Sequence[str],
    controller_index: int = 0,
    gif: bool = True,
    stride: int = 10,
    stems: Sequence[str] | None = None,
    overwrite: bool = False,
) -> list[pathlib.Path]:
    """A trajectory PNG (every start's path) and an animated GIF (the first
    start) per room, of controller ``controller_index``: files
    ``trajectory_<stem>_<room>.png`` / ``.gif`` (``stem`` from ``stems``,
    default the label made file-safe; ``<room>`` from :func:`picture_stems`).

    Returns the paths written.

    Raises:
        UserError: one of the files exists and ``overwrite`` is false
            (checked before anything is written).
    """
    from gepjax.experiments import status
    from gepjax.experiments.names import safe_name
    from sims.wallfollow.render import animate_rollout, save_room_figure

    if result.trajectory is None:
        raise ValueError("pictures need rollouts with trajectory=True")
    d = pathlib.Path(directory)
    c = controller_index
    label = labels[c]
    controller_stem = stems[c] if stems else safe_name(label.replace("/", "_"))
    existing = [p for p in picture_paths(d, controller_stem, result.room_names, gif) if os.path.lexists(p)]
    if existing and not overwrite:
        raise UserError(
            str(existing[0]), "exists (an earlier evaluate's output): pass --overwrite to replace it, or another --out"
        )
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for r, (room, stem) in enumerate(zip(result.rooms, picture_stems(controller_stem, result.room_names))):
        paths = [t[~np.isnan(t[:, 0])] for t in result.trajectory[c, r]]
        f = result.fitness[c, r]
        title = (
            f"{label} in {room.name}\nfitness {np.mean(f):.0f}, covered {np.mean(result.covered[c, r]):.0f}"
            f"/{room.wall_adjacent_count}, collisions {np.mean(result.collisions[c, r]):.0f}"
            + (f" (mean of {len(f)} starts)" if len(f) > 1 else "")
        )
        png = d / f"{stem}.png"
        save_room_figure(room, png, trajectory=paths[0] if len(paths) == 1 else paths, title=title)
        out.append(png)
        if gif:
            g = d / f"{stem}.gif"
            frame = [
                0,
                -(-len(paths[0]) // stride) + bool((len(paths[0]) - 1) % stride),
            ]  # progress_callback updates it
            with status.waiting(
                f"drawing the GIF {g.name}: {frame[1]} frames ...",
                repeat=lambda: f"drawing the GIF {g.name}: frame {frame[0] + 1} of {frame[1]}",  # noqa: B023
            ):
                animate_rollout(
                    room,
                    paths[0],
                    g,
                    stride=stride,
                    title=f"{label} in {room.name}",
                    progress=lambda k, n: frame.__setitem__(slice(None), [k, n]),  # noqa: B023
                )
            out.append(g)
    return out
