"""The robot's config fields (flat TOML keys), declared apart from the
problem so that a config learns them without importing the simulator: the
evaluation's length, the motion and sensing model, noise, the training and
held-out rooms, and the penalties of equation 8."""

from __future__ import annotations

import math

from gepjax import _checks
from gepjax.experiments.fields import ConfigError, Field, _enum, _float, _int, _optional

from .task import ROOM_FITNESS, TRAIN_ON

# The paper's evaluation: 50 virtual seconds (1000 steps of 0.05 s).
SECONDS = 50.0


SCHEDULES = ("simbad", "even")
COLLISIONS = ("swept", "predicted", "cell")


def _hz(key, v):
    if v == "every_step" or v is None:
        return "every_step"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(key, f"must be 'every_step' or a number of refreshes per second > 0, got {v!r}")
    return _checks.float32(key, v, ConfigError)


_hz.kind = "'every_step' | number > 0"


def _test_rooms(key, v):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) and x.strip() for x in v):
        raise ConfigError(key, f"must be a list of room names, sets or map files, got {v!r}")
    return tuple(x.strip() for x in v)


_test_rooms.kind = "list of room names"


# ``sims.wallfollow.robot.DEFAULTS``, typed again so that the config learns
# the robot's fields without importing the simulator (tests/problems/
# test_registry.py holds them equal); ``None``: no wheel-speed clip.
SIM_DEFAULTS = dict(
    dt=0.05,
    wheel_distance=0.3,
    max_wheel_speed=None,
    sensor_noise=0.0,
    motor_noise=0.0,
    collision_penalty=5.0,
    wander_penalty=1000.0,
    stationary_penalty=1000.0,
)


def _sim_default(name):
    return SIM_DEFAULTS[name]


FIELDS = (
    Field("seconds", SECONDS, _float(0.0, strict=True), "virtual seconds per evaluation"),
    Field("dt", _sim_default("dt"), _float(0.0, strict=True), "simulation step, s (simbad: 20 frames per second)"),
    Field(
        "wheel_distance",
        _sim_default("wheel_distance"),
        _float(0.0, strict=True),
        "wheel distance l, m (simbad passes the robot radius)",
    ),
    Field(
        "max_wheel_speed",
        _sim_default("max_wheel_speed"),
        _optional(_float(0.0, strict=True)),
        "clip wheel speeds to this, m/s ('none' = the paper)",
        sweep=True,
    ),
    Field(
        "sensor_hz",
        "every_step",
        _hz,
        "IR refreshes per virtual second ('every_step' = every step; simbad's "
        "RobotFactory sonar belt: 3, a belt's device default: 1)",
        sweep=True,
    ),
    Field(
        "sensor_schedule",
        "simbad",
        _enum(SCHEDULES),
        "refresh rule at sensor_hz: 'simbad' (simbad 1.4's "
        "accumulator, frames 0, 13, 20, 26, ... at 3 Hz) or 'even' (every 1/(hz dt) steps)",
        sweep=True,
    ),
    Field(
        "collision",
        "swept",
        _enum(COLLISIONS),
        "collision rule: 'swept' disc along the move, 'predicted' "
        "(simbad: the disc at the predicted pose only), 'cell' (the paper: the centre enters a wall cell)",
    ),
    Field(
        "sensor_noise",
        _sim_default("sensor_noise"),
        _float(0.0),
        "IR noise, m (Gaussian per refresh, held, clipped to the range)",
        sweep=True,
    ),
    Field(
        "motor_noise",
        _sim_default("motor_noise"),
        _float(0.0),
        "wheel-speed noise: speed x (1 + N(0, this)) per step, after the clip",
        sweep=True,
    ),
    Field("noise_trials", 1, _int(1), "rollouts per evaluation under noise, fitness their mean"),
    Field(
        "train_on",
        "each",
        _enum(TRAIN_ON),
        "'each': one set of runs per room (a set such as "
        "'generated:0-7' or a folder expands to one per room; 'a+b' is one joint set); 'all': one set of runs "
        "trained on every listed room at once",
    ),
    Field(
        "room_fitness",
        "mean",
        _enum(ROOM_FITNESS),
        "fitness of a joint set: the mean or the min over its rooms of equation 8 / the room's maximum (maximum 1.0)",
    ),
    Field(
        "test_rooms",
        (),
        _test_rooms,
        "held-out rooms (names, sets, map files, folders) where the report "
        "evaluates every run's best controller (generalisation.md); [] = none",
        list_valued=True,
    ),
    Field("test_starts", 10, _int(0), "random wall-adjacent start poses per test room, beside the map's start"),
    Field(
        "collision_penalty",
        _sim_default("collision_penalty"),
        _float(0.0),
        "C of equation 8, per blocked step",
        sweep=True,
    ),
    Field(
        "wander_penalty",
        _sim_default("wander_penalty"),
        _float(0.0),
        "Wp of equation 8, per non-wall-adjacent cell visited",
        sweep=True,
    ),
    Field(
        "stationary_penalty",
        _sim_default("stationary_penalty"),
        _float(0.0),
        "penalty when the robot never leaves its start cell",
        sweep=True,
    ),
)
