"""The paper's wall-following robot (section IV), registered as the task
``wallfollow``: the only part of gepjax that imports ``sims``.

The problem declares what the runner needs and nothing outside this package
tests for it by name: the 8 sensor terminals (Table II), two outputs (one
gene per wheel, gene 1 left), the rooms (Table I's env1 and env2, any map
file), the robot's config fields with their defaults taken from
``sims.wallfollow``'s own parameters, their checks, and hooks for the
trajectory figures, single-controller rollouts and the bench.

Modules: :mod:`.task` (controller, fitness, task parameters, rooms and
joint training sets), :mod:`.figures` (trajectory pictures of a results
folder), :mod:`.reports` (noise robustness, generalisation to held-out
rooms), :mod:`.studies` (the fidelity and generalisation studies'
summaries, run by ``gepjax study``), :mod:`.paper` (Table IV's counts),
:mod:`.bench`
(the simulator's share of a generation, the NumPy reference baseline).
"""

from __future__ import annotations

import math

from gepjax.errors import UserError
from gepjax.experiments.fields import ConfigError, Field, _enum, _float, _int, _optional
from gepjax.task import Problem, register_task
from sims.wallfollow import SENSOR_NAMES
from sims.wallfollow.robot import DEFAULTS as _SIM

from . import task as _task

# The paper's evaluation: 50 virtual seconds (1000 steps of 0.05 s).
SECONDS = 50.0


SCHEDULES = ("simbad", "even")
COLLISIONS = ("swept", "predicted", "cell")


def _hz(key, v):
    if v == "every_step" or v is None:
        return "every_step"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(key, f"must be 'every_step' or a number of refreshes per second > 0, got {v!r}")
    return float(v)


_hz.kind = "'every_step' | number > 0"


def _test_rooms(key, v):
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) and x.strip() for x in v):
        raise ConfigError(key, f"must be a list of room names, sets or map files, got {v!r}")
    return tuple(x.strip() for x in v)


_test_rooms.kind = "list of room names"


def _sim_default(name):
    v = _SIM[name]
    return None if name == "max_wheel_speed" and math.isinf(v) else float(v)


FIELDS = (
    Field("seconds", SECONDS, _float(0.0, strict=True), "virtual seconds per evaluation"),
    Field("dt", _sim_default("dt"), _float(0.0, strict=True), "simulation step, s (simbad: 20 frames per second)"),
    Field("wheel_distance", _sim_default("wheel_distance"), _float(0.0, strict=True),
          "wheel distance l, m (simbad passes the robot radius)"),
    Field("max_wheel_speed", _sim_default("max_wheel_speed"), _optional(_float(0.0, strict=True)),
          "clip wheel speeds to this, m/s ('none' = the paper)", sweep=True),
    Field("sensor_hz", "every_step", _hz, "IR refreshes per virtual second ('every_step' = every step; simbad's "
          "RobotFactory sonar belt: 3, a belt's device default: 1)", sweep=True),
    Field("sensor_schedule", "simbad", _enum(SCHEDULES), "refresh rule at sensor_hz: 'simbad' (simbad 1.4's "
          "accumulator, frames 0, 13, 20, 26, ... at 3 Hz) or 'even' (every 1/(hz dt) steps)", sweep=True),
    Field("collision", "swept", _enum(COLLISIONS), "collision rule: 'swept' disc along the move, 'predicted' "
          "(simbad: the disc at the predicted pose only), 'cell' (the paper: the centre enters a wall cell)"),
    Field("sensor_noise", _sim_default("sensor_noise"), _float(0.0), "IR noise, m (Gaussian per refresh, held, "
          "clipped to the range)", sweep=True),
    Field("motor_noise", _sim_default("motor_noise"), _float(0.0), "wheel-speed noise: speed x (1 + N(0, this)) per "
          "step, after the clip", sweep=True),
    Field("noise_trials", 1, _int(1), "rollouts per evaluation under noise, fitness their mean"),
    Field("train_on", "each", _enum(_task.TRAIN_ON), "'each': one set of runs per room (a set such as "
          "'generated:0-7' or a folder expands to one per room; 'a+b' is one joint set); 'all': one set of runs "
          "trained on every listed room at once"),
    Field("room_fitness", "mean", _enum(_task.ROOM_FITNESS), "fitness of a joint set: the mean or the min over "
          "its rooms of equation 8 / the room's maximum (maximum 1.0)"),
    Field("test_rooms", (), _test_rooms, "held-out rooms (names, sets, map files, folders) where the report "
          "evaluates every run's best controller (generalisation.md); [] = none", list_valued=True),
    Field("test_starts", 10, _int(0), "random wall-adjacent start poses per test room, beside the map's start"),
    Field("collision_penalty", _sim_default("collision_penalty"), _float(0.0), "C of equation 8, per blocked step",
          sweep=True),
    Field("wander_penalty", _sim_default("wander_penalty"), _float(0.0),
          "Wp of equation 8, per non-wall-adjacent cell visited", sweep=True),
    Field("stationary_penalty", _sim_default("stationary_penalty"), _float(0.0),
          "penalty when the robot never leaves its start cell", sweep=True),
)


# Steps per evaluation a config accepts: a mistyped seconds or dt (1e9 steps)
# would otherwise look like a hung command.  100x the paper's 1000.
MAX_STEPS = 100_000


class WallFollow(Problem):
    """Wall following in a room of 1 m cells (section IV; equation 8)."""

    name = "wallfollow"
    description = "wall-following robot (the paper, section IV): 8 IR sensors, one gene per wheel"
    terminals = tuple(SENSOR_NAMES)
    n_outputs = 2
    outputs_doc = "one gene per wheel, gene 1 left, combine = 'multi'"
    fields = FIELDS
    config_example = {"rooms": ["env1"], "seconds": 2.0, "population": 10}

    def default_instances(self):
        return ("env1", "env2")

    def check(self, cfg) -> None:
        bad = [t for t in cfg.terminals if t not in SENSOR_NAMES]
        if bad:
            raise UserError("terminals", f"wallfollow terminals must be sensors {list(SENSOR_NAMES)}, got unknown {bad}")
        steps = cfg.seconds / cfg.dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise UserError("seconds", f"must be a whole number of steps of dt = {cfg.dt}, got {cfg.seconds}")
        if steps > MAX_STEPS:
            raise UserError("seconds", f"{cfg.seconds} s at dt = {cfg.dt} is {round(steps)} steps per evaluation; at "
                            f"most {MAX_STEPS} (the paper: 1000)")

    # Config keys of earlier versions, with what replaced them.
    renamed_fields = {"sensor_period": "replaced by sensor_hz (refreshes per second, or 'every_step') and "
                                       "sensor_schedule ('simbad' | 'even'); sensor_period = P is sensor_hz = 1/(P dt), "
                                       "sensor_schedule = 'even'"}

    def program_key(self, cfg) -> tuple:
        """Noise-free variants compile apart from noisy ones: drawing noise
        costs about 3.5x per robot-step even at level 0."""
        return (cfg.sensor_noise > 0 or cfg.motor_noise > 0,)

    def task(self, cfg, unroll: int = 1, group=None, **options):
        """The static task; ``group``: every config sharing the compiled
        program (noise is drawn when any of them has a noise level)."""
        group = [cfg] if group is None else list(group)
        noisy = any(c.sensor_noise > 0 or c.motor_noise > 0 for c in group)
        entries = _task.room_entries(cfg)
        room_fitness = level = None
        if _task.joint(entries):
            room_fitness = cfg.room_fitness
            level = _task.joint_success_level(entries, room_fitness)
        return _task.wallfollow_task(cfg.spec(), _task.n_steps(cfg), unroll, cfg.collision, noisy,
                                     cfg.noise_trials if noisy else 1, room_fitness, level)

    def instances(self, cfg):
        if cfg.test_rooms:  # held-out rooms load (and fail) before anything compiles
            from .reports import test_room_names

            test_room_names(cfg.test_rooms)
        return _task.instances(cfg)

    def work(self, cfg) -> int:
        return _task.work(cfg)

    # --- hooks -------------------------------------------------------------
    def hook_figures(self, result, directory):
        """The robot's part of the report: trajectory PNGs of the best run of
        each variant and room; under noise, the robustness table
        (``robustness.md``/``.csv``, :func:`.reports.robustness`); with
        ``test_rooms``, the held-out evaluation (``generalisation.md``/``.csv``,
        :func:`.reports.generalisation`)."""
        from . import reports
        from .figures import trajectory_figures

        written = list(trajectory_figures(result, directory))
        written += reports.robustness(result, directory)
        written += reports.generalisation(result, directory)
        return written

    def hook_rollout(self, cfg, genes, weights, room_index: int):
        """Replay one chromosome in one of the config's rooms, with its trajectory."""
        from .figures import best_rollout

        return best_rollout(cfg, genes, weights, room_index)

    def hook_bench(self):
        """The bench's robot parts: ablation and the NumPy reference baseline."""
        from . import bench

        return bench

    def hook_export(self, cfg, room=None):
        """What an exported controller records about the robot: inputs,
        outputs, every simulator field and the training rooms of the
        results' room entry ``room`` (:func:`.controllers.export_fields`)."""
        from .controllers import export_fields

        return export_fields(cfg, room)

    def hook_evaluate(self):
        """The controller-evaluation backend: rollouts of any controller in
        any room from the map's or random starts, and their pictures
        (:mod:`.controllers`)."""
        from . import controllers

        return controllers


register_task("wallfollow", WallFollow)
