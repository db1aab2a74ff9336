"""The wall-following robot of the paper (section IV, equation 8, Tables I-II),
simulated in pure JAX after simbad (docs/design.md).

Public API (one robot; ``jax.vmap`` for many, or ``rollout_batch``):

- rooms: ``room_from_map``, ``Room``, ``RoomArrays``, ``stack_rooms``; by
  name (built-in, generated, a map file, a folder): ``load_room``,
  ``load_rooms``, ``NamedRoom``, ``BUILTIN_ROOMS``; generated rooms:
  ``generate_room``, ``generate_room_info``, ``generate_rooms``,
  ``GeneratedRoom`` (``load_room("generated:3")``)
- robot: ``SimParams``, ``sim_params``, ``drive``, ``step_robot``, ``sense``
- runs: ``rollout``, ``rollout_batch``, ``RolloutResult``,
  ``COLLISION_MODES``, ``noise_normals``; sensor refresh masks:
  ``sensor_schedule``
- errors: ``SimError``, the base of ``MapError`` and ``SimParamsError``
- gymnax: ``make_env``, ``WallFollowEnv`` (``env``; imported on first use,
  so that ``import sims`` loads no gymnax or flax)
- submodules: ``reference`` (NumPy float64 truth), ``follower`` (a
  hand-written wall follower), ``schedule``, ``generate``, ``roomcheck``
  (the size limits of a map and whether the robot can use a room),
  ``render`` (matplotlib, imported on demand).
"""

from .errors import MapError, SimError, SimParamsError
from .generate import GeneratedRoom, generate_room, generate_room_info, generate_rooms
from .geometry import SENSOR_NAMES
from .robot import SimParams, drive, sim_params
from .roomnames import BUILTIN_ROOMS, NamedRoom, load_room, load_rooms
from .rooms import CELL_FREE, CELL_WALL, CELL_WALL_ADJACENT, Room, RoomArrays, room_from_map, stack_rooms
from .schedule import sensor_schedule
from .simulate import COLLISION_MODES, RolloutResult, noise_normals, rollout, rollout_batch, sense, step_robot

_LAZY = ("make_env", "WallFollowEnv")


def __getattr__(name):
    # The gymnax environment loads gymnax and flax: only when asked for.
    if name in _LAZY:
        from . import env

        return getattr(env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BUILTIN_ROOMS",
    "CELL_FREE",
    "CELL_WALL",
    "CELL_WALL_ADJACENT",
    "COLLISION_MODES",
    "GeneratedRoom",
    "MapError",
    "NamedRoom",
    "Room",
    "RoomArrays",
    "RolloutResult",
    "SENSOR_NAMES",
    "SimError",
    "SimParams",
    "SimParamsError",
    "WallFollowEnv",
    "drive",
    "generate_room",
    "generate_room_info",
    "generate_rooms",
    "load_room",
    "load_rooms",
    "make_env",
    "noise_normals",
    "rollout",
    "rollout_batch",
    "room_from_map",
    "sense",
    "sensor_schedule",
    "sim_params",
    "stack_rooms",
    "step_robot",
]
