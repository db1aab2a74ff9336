"""The robot task: the adapter between the engine and ``sims.wallfollow``.

Section IV of the paper: each gene's output is one wheel's speed (gene 1
left, gene 2 right, section IV-C-5/6), read from the 8 IR sensors of
Table II, and the fitness is equation (8) over ``seconds / dt`` simulator
steps.  The simulator is deterministic unless the config asks for sensor or
motor noise; noise keys are folded from the fitness key the engine passes,
so noise-free results never depend on them.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gepjax import program as prog_lib
from gepjax.errors import UserError
from gepjax.genome import GenomeSpec
from gepjax.task import Instance, Task

# Wall slots of the rooms of one program: ``None`` pads every room only to the
# largest room's own count (both built-in rooms: 12 segments), measured
# 1.1-1.45x faster than a fixed 16 (benchmarks/sim_bench.py).
MAX_SEGMENTS = None

# How often the robot's fitness has been traced (a trace counter for the
# "a sweep compiles its evaluation once" check; tracing is a Python-side event).
TRACES: dict[str, int] = {}


class WallfollowParams(NamedTuple):
    """Traced task parameters of the robot task: one room's padded arrays,
    the simulator parameters (penalties, wheel-speed clip, noise levels) and
    the sensor refresh mask ``(n_steps + 1,)`` bool (all true: every step)."""

    room: Any
    sim: Any
    sensor_mask: Any = None


def n_steps(cfg) -> int:
    """Simulator steps per evaluation, ``seconds / dt`` (1000 in the paper)."""
    return int(round(cfg.seconds / cfg.dt))


@functools.lru_cache(maxsize=None)
def wallfollow_task(spec: GenomeSpec, steps: int, unroll: int = 1, collision: str = "swept", noisy: bool = False,
                    trials: int = 1) -> Task:
    """The wall-following task for ``spec`` (cached: one Task object, hence
    one compiled program, per static setting).

    ``collision``: the simulator's collision rule; ``noisy``: draw sensor and
    motor noise (levels in the traced ``SimParams``), ``trials`` rollouts per
    evaluation, fitness their mean.  Noise keys come from the fitness key the
    engine passes: individual ``i``, trial ``t`` uses ``fold_in(fold_in(key,
    i), t)``, never a new split of the run's key, so noise-free runs keep
    their random stream."""
    from sims.wallfollow import rollout

    if spec.n_outputs != 2:
        raise UserError("genes", f"the robot needs two outputs (one gene per wheel, combine='multi'); got {spec.n_outputs}")

    controller = controller_for(spec)

    def one(prog, tp, key):
        return rollout(controller, prog, tp.room, tp.sim, steps, unroll=unroll, sensor_mask=tp.sensor_mask,
                       key=key, collision=collision).fitness

    def fitness(programs, key, tp: WallfollowParams):
        TRACES["wallfollow"] = TRACES.get("wallfollow", 0) + 1
        if not noisy:
            return jax.vmap(lambda prog: one(prog, tp, None))(programs)
        n = jax.tree.leaves(programs)[0].shape[0]

        def noisy_one(prog, i):
            k = jax.random.fold_in(key, i)
            fs = jax.vmap(lambda t: one(prog, tp, jax.random.fold_in(k, t)))(jnp.arange(trials))
            return jnp.mean(fs)

        return jax.vmap(noisy_one)(programs, jnp.arange(n))

    return Task(fitness=fitness, name="wallfollow")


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


def load_rooms(cfg):
    """The ``sims.wallfollow.Room`` objects of a config's ``rooms``."""
    from sims.wallfollow import BUILTIN_ROOMS, MapError, load_room

    rooms = []
    for r in cfg.rooms:
        try:
            rooms.append(load_room(r))
        except MapError as e:
            raise UserError("rooms", f"{r!r}: {e}") from None
        except OSError as e:
            raise UserError("rooms", f"{r!r} is neither a built-in room {list(BUILTIN_ROOMS)} nor a readable map file ({e.strerror or e})") from None
    return rooms


def sim_params_of(cfg):
    """The simulator parameters of a config (``sims.wallfollow.SimParams``)."""
    from sims.wallfollow import SimParamsError, sim_params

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
    except SimParamsError as e:
        raise UserError(getattr(e, "field", "") or "dt", str(e)) from None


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


def instances(cfg) -> list[Instance]:
    """Per-room traced task parameters, padded to one shape, and each room's
    maximum fitness (Table I: its wall-adjacent cells)."""
    from sims.wallfollow import stack_rooms

    rooms = load_rooms(cfg)
    grid = (max(r.shape[0] for r in rooms), max(r.shape[1] for r in rooms))
    stacked = stack_rooms(rooms, MAX_SEGMENTS, grid)
    sim = sim_params_of(cfg)
    mask = sensor_mask_of(cfg)
    return [
        Instance(name, WallfollowParams(jax.tree.map(lambda a, i=i: a[i], stacked), sim, mask), float(room.max_fitness))
        for i, (name, room) in enumerate(zip(cfg.rooms, rooms))
    ]


def max_fitness(cfg) -> np.ndarray:
    """``(R,)`` maximum fitness of the config's rooms."""
    return np.array([r.max_fitness for r in load_rooms(cfg)], np.float64)
