"""The robot task: the adapter between the engine and ``sims.wallfollow``.

Section IV of the paper: each gene's output is one wheel's speed (gene 1
left, gene 2 right, section IV-C-5/6), read from the 8 IR sensors of
Table II, and the fitness is equation (8) over ``seconds / dt`` simulator
steps.  The simulator is deterministic unless the config asks for sensor or
motor noise; noise keys are folded from the fitness key the engine passes,
so noise-free results never depend on them.

Rooms and training sets (:func:`room_entries`).  ``rooms`` lists room
selectors (``sims.wallfollow.load_rooms``: ``env1``, ``generated:0-7``, a map
file, a folder of map files) and keeps one set of runs per *entry*:

- ``train_on = "each"`` (the default): every room is its own entry, named so
  that the name loads it again (:func:`named_rooms`: ``generated:3``,
  ``folder/room.txt``).  Selectors joined with ``+`` (``"env1+env2"``) are
  one *joint* entry: its runs train on all its rooms together.
- ``train_on = "all"``: one joint entry of every listed room, named by the
  entries joined with ``+``.

A joint entry rolls every individual out in each of its rooms in one jitted
call (a vmapped room axis) and scores it by ``room_fitness`` (``"mean"`` or
``"min"``) over its rooms of equation (8) divided by the room's maximum
(Table I), so its maximum is 1.0.  When any entry is joint, every entry is
scored that way (a single room is a joint set of one), so that one success
level serves the compiled program (:func:`joint_success_level`).  Joint
entries with fewer rooms than the largest are padded with a masked copy of
their last room, which costs as much as a real room.
"""

from __future__ import annotations

import functools
import os
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gepjax import program as prog_lib
from gepjax.errors import UserError
from gepjax.genome import GenomeSpec
from gepjax.task import SUCCESS_TOL, Instance, Task

# Wall slots of the rooms of one program: ``None`` pads every room only to the
# largest room's own count (both built-in rooms: 12 segments), because every
# slot costs work in every step (docs/performance.md, ``python -m
# benchmarks.sim_bench --max-segments``).
MAX_SEGMENTS = None

# Per-cell wall lists for the sensors (``sims.wallfollow.cull``): "auto" adds
# them to rooms with many walls (``auto_cells``), "always" to every room, None
# to none; the readings are the same either way, only the speed differs
# (``gepjax bench --scaling`` measures both against the wall count).
CELL_WALLS = "auto"

# How often the robot's fitness has been traced (a trace counter for the
# "a sweep compiles its evaluation once" check; tracing is a Python-side event).
TRACES: dict[str, int] = {}

TRAIN_ON = ("each", "all")
ROOM_FITNESS = ("mean", "min")
JOIN = "+"


class WallfollowParams(NamedTuple):
    """Traced task parameters of the robot task: the room's padded arrays
    (with a leading room axis for a joint entry), the simulator parameters
    (penalties, wheel-speed clip, noise levels), the sensor refresh mask
    ``(n_steps + 1,)`` bool (all true: every step) and, for a joint entry,
    ``room_valid`` ``(N,)`` bool (false: padding)."""

    room: Any
    sim: Any
    sensor_mask: Any = None
    room_valid: Any = None


class Entry(NamedTuple):
    """One entry of the results' room axis: its name, its rooms
    (``sims.wallfollow.Room``) and whether it is a joint training set."""

    name: str
    rooms: tuple
    joint: bool


def n_steps(cfg) -> int:
    """Simulator steps per evaluation, ``seconds / dt`` (1000 in the paper)."""
    return int(round(cfg.seconds / cfg.dt))


def per_trial_fn(controller, steps: int, unroll: int, collision: str, room_fitness):
    """``per_trial(programs, keys, tp) -> (pop,)``: one evaluation of every
    individual, ``keys`` ``(pop,)`` (or ``None``: no noise drawn)."""
    from sims.wallfollow import rollout

    def over_pop(programs, room, tp, keys):
        def one(prog, key):
            return rollout(
                controller,
                prog,
                room,
                tp.sim,
                steps,
                unroll=unroll,
                sensor_mask=tp.sensor_mask,
                key=key,
                collision=collision,
            ).fitness

        if keys is None:
            return jax.vmap(lambda prog: one(prog, None))(programs)
        return jax.vmap(one)(programs, keys)

    def per_trial(programs, keys, tp: WallfollowParams):
        if room_fitness is None:
            return over_pop(programs, tp.room, tp, keys)
        # Rooms outside, robots inside: the simulator's batching rules put
        # the innermost vmap (the robots) on the fast axis.
        n_rooms = tp.room_valid.shape[0]
        if keys is None:
            fs = jax.vmap(lambda room: over_pop(programs, room, tp, None))(tp.room)
        else:
            fs = jax.vmap(
                lambda room, j: over_pop(programs, room, tp, jax.vmap(lambda k: jax.random.fold_in(k, j))(keys))
            )(tp.room, jnp.arange(n_rooms))
        norm = fs / tp.room.max_fitness[:, None]  # (N, pop)
        valid = tp.room_valid[:, None]
        if room_fitness == "mean":
            return jnp.sum(jnp.where(valid, norm, 0.0), axis=0) / jnp.sum(valid).astype(jnp.float32)
        return jnp.min(jnp.where(valid, norm, jnp.inf), axis=0)

    return per_trial


@functools.lru_cache(maxsize=None)
def wallfollow_task(
    spec: GenomeSpec,
    steps: int,
    unroll: int = 1,
    collision: str = "swept",
    noisy: bool = False,
    trials: int = 1,
    room_fitness: str | None = None,
    success_level: float | None = None,
) -> Task:
    """The wall-following task for ``spec`` (cached: one Task object, hence
    one compiled program, per static setting).

    Args:
        spec: the genome layout (two outputs, one per wheel).
        steps: simulator steps per evaluation.
        unroll: the rollout's scan unroll (speed only).
        collision: the simulator's collision rule.
        noisy: draw sensor and motor noise (levels in the traced
            ``SimParams``); ``trials`` rollouts per evaluation, fitness their
            mean.  Noise keys come from the fitness key the engine passes:
            individual ``i``, trial ``t`` uses ``fold_in(fold_in(key, i),
            t)`` (and room ``j`` of a joint entry ``fold_in`` of that with
            ``j``), never a new split of the run's key, so noise-free runs
            keep their random stream.
        trials: rollouts per evaluation under noise.
        room_fitness: ``None`` (the task parameters hold one room; equation
            (8)), or ``"mean"`` / ``"min"``: they hold a room axis and the
            fitness is that statistic over the valid rooms of equation (8)
            over the room's maximum.
        success_level: the absolute success level (``None``: the room's
            maximum less ``SUCCESS_TOL``).

    Returns:
        The :class:`~gepjax.task.Task`.
    """
    if spec.n_outputs != 2:
        raise UserError(
            "genes", f"the robot needs two outputs (one gene per wheel, combine='multi'); got {spec.n_outputs}"
        )
    if room_fitness not in (None, *ROOM_FITNESS):
        raise UserError("room_fitness", f"must be one of {ROOM_FITNESS}, got {room_fitness!r}")

    per_trial = per_trial_fn(controller_for(spec), steps, unroll, collision, room_fitness)

    def fitness(programs, key, tp: WallfollowParams):
        TRACES["wallfollow"] = TRACES.get("wallfollow", 0) + 1
        if not noisy:
            return per_trial(programs, None, tp)
        return jnp.mean(trial_fitness(per_trial, programs, key, tp, trials), axis=0)

    return Task(fitness=fitness, name="wallfollow", success_level=success_level)


def trial_fitness(per_trial, programs, key, tp, trials: int):
    """``(trials, pop)`` fitness of every individual in every noise trial:
    individual ``i``, trial ``t`` draws from ``fold_in(fold_in(key, i), t)``
    (trials outside, robots inside)."""
    n = jax.tree.leaves(programs)[0].shape[0]
    ind_keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n))
    return jax.vmap(lambda t: per_trial(programs, jax.vmap(lambda k: jax.random.fold_in(k, t))(ind_keys), tp))(
        jnp.arange(trials)
    )


def controller_for(spec: GenomeSpec):
    """The robot controller of a decoded program: the readings (in the
    simulator's order F, FL, L, BL, B, BR, R, FR) picked by terminal NAME, so
    a config may list the sensors in any order or use a subset."""
    from sims.wallfollow import SENSOR_NAMES

    idx = tuple(SENSOR_NAMES.index(t) for t in spec.terminals)
    identity = idx == tuple(range(len(SENSOR_NAMES)))

    def controller(program, readings):
        x = readings if identity else readings[jnp.asarray(idx)]
        return prog_lib.apply(spec, program, x)

    return controller


# --- rooms ---------------------------------------------------------------------


def _selectors(item: str) -> list[str]:
    """The selectors of one ``rooms`` entry: ``a+b`` is two, unless the
    whole text is a map file or folder."""
    if JOIN in item and not os.path.exists(item):
        parts = [p.strip() for p in item.split(JOIN)]
        if any(not p for p in parts):
            raise UserError("rooms", f"{item!r}: an empty room name around {JOIN!r}")
        return parts
    return [item]


def named_rooms(selectors, field: str = "rooms") -> list:
    """The rooms of ``selectors``, each with a name that loads it again
    (``sims.wallfollow.load_rooms(..., named=True)``: ``generated:3``,
    ``folder/file.txt``; a one-room selector keeps its own text).

    Args:
        selectors: one room selector or ``Room``, or a sequence of them.
        field: the field a bad selector is reported under.

    Returns:
        ``sims.wallfollow.NamedRoom`` records ``(name, room)``, in order.

    Raises:
        UserError: the simulator's error about a selector (an unknown room,
            a malformed map, a folder without maps), one line naming it; or
            no selector at all, or a room name holding a control character.
    """
    from sims.wallfollow import BUILTIN_ROOMS, Room, SimError, load_rooms

    if isinstance(selectors, (str, os.PathLike, Room)):
        selectors = [selectors]
    if not selectors:
        raise UserError(field, "give at least one room")
    out = []
    for selector in selectors:
        try:
            got = load_rooms(selector, named=True)
        except SimError as e:
            raise UserError(field, f"{selector!r}: {e}") from None
        except OSError as e:
            raise UserError(
                field,
                f"{selector!r} is neither a built-in room {list(BUILTIN_ROOMS)}, a generated set "
                f"nor a readable map file or folder ({e.strerror or e})",
            ) from None
        for name, _ in got:
            # A room's name is a row of history.csv, a cell of success.md and part of file names.
            if any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
                raise UserError(field, f"{name!r}: a room name cannot hold control characters (newline, tab, NUL)")
        out += got
    return out


def room_entries(cfg) -> list[Entry]:
    """The entries of the results' room axis (see the module docstring).

    Args:
        cfg: a scalar wallfollow config (``rooms``, ``train_on``).

    Returns:
        One :class:`Entry` per set of runs, in order.

    Raises:
        UserError: an unknown room, a room twice in one entry, or two
            entries with one name.
    """
    train_on = getattr(cfg, "train_on", "each")
    items = list(cfg.rooms)
    if train_on == "all":
        named = [nr for item in items for s in _selectors(item) for nr in named_rooms(s)]
        entries = [Entry(JOIN.join(items), tuple(r for _, r in named), True)]
        groups = [(entries[0].name, named)]
    else:
        entries, groups = [], []
        for item in items:
            sels = _selectors(item)
            if len(sels) > 1:
                named = [nr for s in sels for nr in named_rooms(s)]
                entries.append(Entry(item, tuple(r for _, r in named), True))
                groups.append((item, named))
            else:
                for name, room in named_rooms(item):
                    entries.append(Entry(name, (room,), False))
    for name, named in groups:
        seen = [n for n, _ in named]
        dup = sorted({n for n in seen if seen.count(n) > 1})
        if dup:
            raise UserError("rooms", f"{name!r} names {dup} more than once")
    names = [e.name for e in entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(
            "rooms",
            f"the rooms {dup} appear more than once (train_on = {train_on!r} runs each room once); list each room once",
        )
    return entries


def joint(entries) -> bool:
    """Whether the entries are scored jointly (any entry is a joint set)."""
    return any(e.joint for e in entries)


def joint_success_level(entries, room_fitness: str) -> float:
    """The success level of jointly scored entries: below 1.0 (every room of
    the entry fully covered without a penalty: exactly 1.0 in float32) by
    less than the smallest step one missed cell can make, so a success
    implies every training room within ``SUCCESS_TOL`` of its maximum, as a
    single room's success does.

    With ``mean`` over ``n`` rooms, a shortfall ``d`` in a room of maximum
    ``m`` lowers the fitness by ``d / (n m)``; the level is ``1 -
    SUCCESS_TOL / (N M)`` with ``N`` the most rooms of an entry and ``M``
    the largest maximum (``min``: ``1 - SUCCESS_TOL / M``).  With one room
    of 72 cells (env1) one missed cell is 1/72 below 1.0; with 8 rooms of
    up to 90 cells, 1/720; the plain rule (``1.0 - SUCCESS_TOL``) would
    accept a missed cell once ``n m`` exceeds 1000."""
    m = max(r.max_fitness for e in entries for r in e.rooms)
    n = max(len(e.rooms) for e in entries) if room_fitness == "mean" else 1
    return 1.0 - SUCCESS_TOL / (n * m)


def sim_params_of(cfg):
    """The simulator parameters of a config (``sims.wallfollow.SimParams``)."""
    from sims.wallfollow import SimError, sim_params

    try:
        return sim_params(
            dt=cfg.dt,
            wheel_distance=cfg.wheel_distance,
            collision_penalty=cfg.collision_penalty,
            wander_penalty=cfg.wander_penalty,
            stationary_penalty=cfg.stationary_penalty,
            max_wheel_speed=float("inf") if cfg.max_wheel_speed is None else cfg.max_wheel_speed,
            sensor_noise=cfg.sensor_noise,
            motor_noise=cfg.motor_noise,
        )
    except SimError as e:
        raise UserError(e.field or "dt", str(e)) from None


def sensor_mask_of(cfg) -> np.ndarray:
    """``(n_steps + 1,)`` bool refresh mask of a config (``sensor_hz``,
    ``sensor_schedule``), computed on the host in float64; the last entry
    (the pipelined rollout's unused prediction) is never read."""
    from sims.wallfollow.schedule import sensor_schedule

    steps = n_steps(cfg)
    try:
        mask = sensor_schedule(steps, cfg.dt, cfg.sensor_hz, cfg.sensor_schedule)
    except ValueError as e:
        raise UserError("sensor_hz", str(e)) from None
    return np.concatenate([mask, [True]]).astype(bool)


def instances(cfg, entries=None) -> list[Instance]:
    """One :class:`~gepjax.task.Instance` per entry (:func:`room_entries`):
    traced task parameters, every room padded to one shape, and the entry's
    maximum fitness (a single room: Table I, its wall-adjacent cells;
    jointly scored entries: 1.0)."""
    from sims.wallfollow import stack_rooms

    entries = room_entries(cfg) if entries is None else entries
    rooms = distinct_rooms(entries)
    index = {id(r): i for i, r in enumerate(rooms)}
    grid = (max(r.shape[0] for r in rooms), max(r.shape[1] for r in rooms))
    stacked = stack_rooms(rooms, MAX_SEGMENTS, grid)
    sim = sim_params_of(cfg)
    if CELL_WALLS is not None:
        from sims.wallfollow.cull import auto_cells, with_cells

        reach = float(sim.radius) + float(sim.sensor_range)
        stacked = auto_cells(stacked, reach) if CELL_WALLS == "auto" else with_cells(stacked, reach)
    mask = sensor_mask_of(cfg)
    if not joint(entries):
        return [
            Instance(
                e.name,
                WallfollowParams(jax.tree.map(lambda a, i=index[id(e.rooms[0])]: a[i], stacked), sim, mask),  # noqa: B008
                float(e.rooms[0].max_fitness),
            )
            for e in entries
        ]
    n = max(len(e.rooms) for e in entries)
    out = []
    for e in entries:
        idx = [index[id(r)] for r in e.rooms]
        idx += [idx[-1]] * (n - len(idx))
        valid = np.arange(n) < len(e.rooms)
        room = jax.tree.map(lambda a, ix=np.asarray(idx): a[ix], stacked)  # noqa: B008
        out.append(Instance(e.name, WallfollowParams(room, sim, mask, valid), 1.0))
    return out


def distinct_rooms(entries) -> list:
    """The distinct rooms of ``entries``, in order of first appearance."""
    out, seen = [], set()
    for e in entries:
        for r in e.rooms:
            if id(r) not in seen:
                seen.add(id(r))
                out.append(r)
    return out


def max_fitness(cfg) -> np.ndarray:
    """``(R,)`` maximum fitness of the config's entries."""
    return np.array([i.max_fitness for i in instances(cfg)], np.float64)


def work(cfg) -> int:
    """Simulator steps per evaluation of one individual: steps x rooms of
    the largest entry (when scored jointly) x noise trials."""
    entries = room_entries(cfg)
    rooms = max(len(e.rooms) for e in entries) if joint(entries) else 1
    noisy = cfg.sensor_noise > 0 or cfg.motor_noise > 0
    return n_steps(cfg) * rooms * (cfg.noise_trials if noisy else 1)
