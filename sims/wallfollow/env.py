"""The wall-following robot as a gymnax environment.

``make_env(room="env2", **fields)`` returns ``(env, params)`` as
``gymnax.make`` does; ``WallFollowEnv`` subclasses gymnax's ``Environment``
and ``EnvParams`` holds the room (``RoomArrays``), every ``SimParams`` field,
the sensor refresh mask, the steps per episode and, as static fields, the
collision rule and whether noise is drawn.

- observation: the 8 readings (metres from the perimeter) in the order F,
  FL, L, BL, B, BR, R, FR;
- action: ``(v_left, v_right)`` in m/s, clipped to ``max_wheel_speed``;
- reward: the step's increment of equation (8) of "Evolving Robotic
  Neuro-Controllers Using Gene Expression Programming" (0 before the first
  step), so an episode's return is ``rollout``'s fitness for the same
  controller, room, schedule and noise key (the key given to ``reset``);
- truncated after ``max_steps_in_episode`` steps; never terminated.

A step is one iteration of ``rollout``'s scan taken apart: the action is
clipped, noised and driven (``predict_move``), the move is settled by the
collision rule (``settle_move``), and the new pose is sensed
(``sense_step``), with step ``k``'s noise drawn from ``fold_in(key, k)``.

This module imports gymnax and flax; ``import sims`` does not load it
(``sims.wallfollow.make_env`` imports it on first use).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import environment, spaces

from . import fitness as fit
from .geometry import SENSOR_NAMES
from .robot import DEFAULTS, SimParams, sim_params
from .roomnames import load_room
from .rooms import Room, RoomArrays
from .schedule import EVERY_STEP, sensor_schedule
from .simulate import _check_collision, _pose, _step_normals, predict_move, sense_step, settle_move


@struct.dataclass
class EnvState(environment.EnvState):
    """One robot's episode: pose, held readings, visited cells (a bit set),
    blocked steps, equation (8) so far (0 before the first step) and the
    episode's noise key (the key given to ``reset``)."""

    x: jax.Array
    y: jax.Array
    theta: jax.Array
    readings: jax.Array
    visited: jax.Array
    collisions: jax.Array
    fitness: jax.Array
    key: jax.Array
    time: int


@struct.dataclass
class EnvParams(environment.EnvParams):
    """The room, every simulator parameter (``SimParams``' fields, traced),
    the refresh mask ``(max_steps_in_episode + 1,)`` bool (entry ``k``:
    fresh readings at step ``k``), and, static, the collision rule and
    ``noisy`` (draw noise; ``make_env`` sets it when a noise level is
    positive: a level set later by ``replace`` needs ``noisy=True``)."""

    room: RoomArrays = None
    dt: float = DEFAULTS["dt"]
    radius: float = DEFAULTS["radius"]
    wheel_distance: float = DEFAULTS["wheel_distance"]
    sensor_range: float = DEFAULTS["sensor_range"]
    collision_penalty: float = DEFAULTS["collision_penalty"]
    wander_penalty: float = DEFAULTS["wander_penalty"]
    stationary_penalty: float = DEFAULTS["stationary_penalty"]
    max_wheel_speed: float = DEFAULTS["max_wheel_speed"]
    sensor_noise: float = DEFAULTS["sensor_noise"]
    motor_noise: float = DEFAULTS["motor_noise"]
    sensor_mask: jax.Array = None
    max_steps_in_episode: int = 1000
    collision: str = struct.field(pytree_node=False, default="swept")
    noisy: bool = struct.field(pytree_node=False, default=False)

    @property
    def sim(self) -> SimParams:
        """The simulator's ``SimParams`` of these fields."""
        return SimParams(*(jnp.asarray(getattr(self, f), jnp.float32) for f in SimParams._fields))


def _params(
    room, steps: int, sensor_hz, sensor_schedule_mode: str, sensor_mask, collision: str, sim_fields: dict
) -> EnvParams:
    _check_collision(collision)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    sim = sim_params(**sim_fields)
    room = room if isinstance(room, Room) else load_room(room)
    if sensor_mask is None:
        # The configured dt, not its float32: simbad's float64 accumulator decides ties at whole seconds.
        sensor_mask = sensor_schedule(
            int(steps), float(sim_fields.get("dt", DEFAULTS["dt"])), sensor_hz, sensor_schedule_mode
        )
    mask = np.asarray(sensor_mask, bool)
    if mask.shape not in ((steps,), (steps + 1,)):
        raise ValueError(f"sensor_mask must have shape ({steps},) or ({steps + 1},), got {mask.shape}")
    mask = np.concatenate([mask, np.zeros(steps + 1 - mask.shape[0], bool)])
    noisy = float(sim.sensor_noise) > 0.0 or float(sim.motor_noise) > 0.0
    return EnvParams(
        room=room.arrays(None),
        **sim._asdict(),
        sensor_mask=jnp.asarray(mask),
        max_steps_in_episode=int(steps),
        collision=collision,
        noisy=noisy,
    )


class WallFollowEnv(environment.Environment[EnvState, EnvParams]):
    """The robot of section IV in a room of 1 m cells (module docstring).

    Args:
        room: a room ``load_room`` accepts (``"env1"``, ``"env2"``,
            ``"generated:3"``, a map file) or a ``Room``.
        steps: steps per episode (the paper: 1000, 50 virtual seconds).
        sensor_hz: refreshes per virtual second, or ``"every_step"``.
        sensor_schedule: ``"simbad"`` or ``"even"`` (``sensor_schedule``).
        sensor_mask: an explicit refresh mask ``(steps,)`` instead.
        collision: ``"swept"``, ``"predicted"`` or ``"cell"``.
        **sim_fields: ``SimParams`` fields (``max_wheel_speed``,
            ``sensor_noise``, ``motor_noise``, penalties, ``dt``, ...).

    Raises ``ValueError`` (``SimParamsError``, ``MapError``) for bad values.
    """

    def __init__(
        self,
        room="env2",
        steps: int = 1000,
        sensor_hz=EVERY_STEP,
        sensor_schedule: str = "simbad",
        sensor_mask=None,
        collision: str = "swept",
        **sim_fields,
    ):
        super().__init__()
        self.room_name = room.name if isinstance(room, Room) else str(room)
        self._default = _params(room, steps, sensor_hz, sensor_schedule, sensor_mask, collision, sim_fields)
        self.obs_shape = (len(SENSOR_NAMES),)

    @property
    def default_params(self) -> EnvParams:
        return self._default

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        room, sim = params.room, params.sim
        start = _pose(room.start[0], room.start[1], room.start[2])
        readings, _ = sense_step(
            room, sim, start, 0, params.sensor_mask[0], jnp.zeros(8, jnp.float32), key if params.noisy else None
        )
        visited = fit.cell_bit(start.x, start.y, room.grid_cols, room.adjacent_bits.shape[-1])
        state = EnvState(
            x=start.x,
            y=start.y,
            theta=start.theta,
            readings=readings,
            visited=visited,
            collisions=jnp.zeros((), jnp.int32),
            fitness=jnp.zeros((), jnp.float32),
            key=key,
            time=jnp.zeros((), jnp.int32),
        )
        return readings, state

    def step_env(self, key: jax.Array, state: EnvState, action, params: EnvParams):
        del key  # the episode's noise key is in the state: step k draws from fold_in(state.key, k)
        room, sim, k = params.room, params.sim, state.time
        action = jnp.asarray(action, jnp.float32)
        noise_key = state.key if params.noisy else None
        motor = None if noise_key is None else _step_normals(noise_key, k)[1]
        pose = _pose(state.x, state.y, state.theta)
        move = predict_move(room, sim, pose, action[0], action[1], motor, params.collision)
        pose, blocked = settle_move(room, sim, pose, move, params.collision)
        visited = state.visited | fit.cell_bit(pose.x, pose.y, room.grid_cols, room.adjacent_bits.shape[-1])
        collisions = state.collisions + blocked.astype(jnp.int32)
        covered, wandering, stationary = fit.cell_counts(visited, room)
        f = fit.fitness(covered, collisions, wandering, stationary, sim)
        refresh = params.sensor_mask[jnp.minimum(k + 1, params.sensor_mask.shape[0] - 1)]
        readings, _ = sense_step(room, sim, pose, k + 1, refresh, state.readings, noise_key)
        new = EnvState(
            x=pose.x,
            y=pose.y,
            theta=pose.theta,
            readings=readings,
            visited=visited,
            collisions=collisions,
            fitness=f,
            key=state.key,
            time=k + 1,
        )
        reward = f - state.fitness
        info = {"fitness": f, "blocked": blocked}
        return jax.lax.stop_gradient(readings), jax.lax.stop_gradient(new), reward, jnp.zeros((), bool), info

    def observe(self, key, state: EnvState, action, params: EnvParams) -> jax.Array:
        return state.readings

    def is_terminated(self, state: EnvState, params: EnvParams) -> jax.Array:
        return jnp.zeros((), bool)

    @property
    def name(self) -> str:
        return f"WallFollow-{self.room_name}"

    @property
    def num_actions(self) -> int:
        return 2

    def action_space(self, params: EnvParams | None = None) -> spaces.Box:
        """Wheel speeds ``(v_left, v_right)``, m/s, within ``max_wheel_speed``."""
        params = self.default_params if params is None else params
        vmax = jnp.asarray(params.max_wheel_speed, jnp.float32)
        return spaces.Box(-vmax, vmax, (2,), jnp.float32)

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        """The 8 readings, metres from the perimeter, in ``[0, sensor_range]``."""
        params = self.default_params if params is None else params
        return spaces.Box(0.0, jnp.asarray(params.sensor_range, jnp.float32), self.obs_shape, jnp.float32)

    def state_space(self, params: EnvParams | None = None) -> spaces.Dict:
        params = self.default_params if params is None else params
        rows, cols = params.room.cell_class.shape[-2:]
        return spaces.Dict(
            {
                "x": spaces.Box(0.0, float(cols), (), jnp.float32),
                "y": spaces.Box(0.0, float(rows), (), jnp.float32),
                "theta": spaces.Box(-math.pi, math.pi, (), jnp.float32),
                "time": spaces.Discrete(int(params.max_steps_in_episode) + 1),
            }
        )


def make_env(room="env2", **fields) -> tuple[WallFollowEnv, EnvParams]:
    """``(env, params)`` as ``gymnax.make`` returns them; ``fields`` are
    :class:`WallFollowEnv`'s arguments (steps, sensor_hz, sensor_schedule,
    sensor_mask, collision, max_wheel_speed, noise levels, penalties, ...).

    Examples:
        >>> env, params = make_env("env1", steps=100, sensor_hz=3)
        >>> env.name, env.num_actions, int(params.max_steps_in_episode)
        ('WallFollow-env1', 2, 100)
    """
    env = WallFollowEnv(room, **fields)
    return env, env.default_params


__all__ = ["EnvParams", "EnvState", "WallFollowEnv", "make_env"]
