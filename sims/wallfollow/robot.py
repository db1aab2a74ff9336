"""The robot: simulation parameters and simbad's differential drive, in JAX.

docs/design.md (figures from simbad 1.4: step ``dt = 0.05`` s, radius
0.3 m, sensor range 1.5 m, wheel distance = radius by default; the drive in
its numerically stable form); paper section IV-A (differential drive) and
equation (8) (collision penalty ``C`` = 5, wandering penalty ``Wp`` = 1000).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp

from .errors import SimParamsError
from .geometry import sincos


class SimParams(NamedTuple):
    """Traced simulator parameters (f32 scalars; vmap-able for sweeps).

    Fields:
      dt: step in seconds (simbad: 20 frames per virtual second).
      radius: robot radius, metres.
      wheel_distance: ``l`` in ``omega = (vr - vl) / l``, metres (simbad
        passes the radius).
      sensor_range: IR range from the perimeter, metres.
      collision_penalty: ``C`` of equation (8), per blocked step.
      wander_penalty: ``Wp`` of equation (8), per newly visited free cell
        that is not wall-adjacent.
      stationary_penalty: charged once when the robot never leaves its start
        cell (equation (8)'s "remaining stationary"; docs/design.md: ``Wp``).
      max_wheel_speed: wheel speeds are clipped to ``[-max, max]`` m/s;
        ``inf`` (default) clips nothing, as in the paper.
      sensor_noise: standard deviation (metres) of the Gaussian noise added
        to each distance reading, drawn once per refresh and held with the
        reading, the sum clipped to ``[0, sensor_range]``; 0 (default) draws
        nothing.  Needs a PRNG ``key`` for ``rollout``.
      motor_noise: relative standard deviation of the wheel speeds: each
        wheel's speed is multiplied by ``1 + N(0, motor_noise)`` every step,
        after the ``max_wheel_speed`` clip; 0 (default) draws nothing.

    When the readings refresh is not a parameter here but a per-step mask
    (``schedule.sensor_schedule``, passed to ``rollout`` as
    ``sensor_mask``), so that these fields stay scalars and vmapping over
    them stays cheap.
    """

    dt: jnp.ndarray
    radius: jnp.ndarray
    wheel_distance: jnp.ndarray
    sensor_range: jnp.ndarray
    collision_penalty: jnp.ndarray
    wander_penalty: jnp.ndarray
    stationary_penalty: jnp.ndarray
    max_wheel_speed: jnp.ndarray
    sensor_noise: jnp.ndarray
    motor_noise: jnp.ndarray


DEFAULTS = dict(
    dt=0.05,
    radius=0.3,
    wheel_distance=0.3,
    sensor_range=1.5,
    collision_penalty=5.0,
    wander_penalty=1000.0,
    stationary_penalty=1000.0,
    max_wheel_speed=math.inf,
    sensor_noise=0.0,
    motor_noise=0.0,
)

# (lower bound, lower bound inclusive?) per field; every field must be a real
# number, and only max_wheel_speed may be infinite.
_BOUNDS = dict(
    dt=(0.0, False),
    radius=(0.0, False),
    wheel_distance=(0.0, False),
    sensor_range=(0.0, False),
    collision_penalty=(0.0, True),
    wander_penalty=(0.0, True),
    stationary_penalty=(0.0, True),
    max_wheel_speed=(0.0, False),
    sensor_noise=(0.0, True),
    motor_noise=(0.0, True),
)


def sim_params(**overrides) -> SimParams:
    """``SimParams`` with docs/design.md's defaults and the given overrides.

    ``stationary_penalty`` follows ``wander_penalty`` unless given itself.
    Raises ``SimParamsError`` naming the field for unknown names, non-numbers,
    NaN, infinities (except ``max_wheel_speed``) and out-of-range values.
    ``sensor_period`` raises too, naming what does its job (a refresh mask
    from ``sensor_schedule`` with a ``sensor_hz``): when the readings refresh
    is a traced per-step mask, not a parameter, so that these fields stay
    scalars.
    """
    if "sensor_period" in overrides:
        period = overrides.pop("sensor_period")
        raise SimParamsError(
            f"sensor_period={period!r} is no longer a simulator parameter: build the refresh mask with "
            "sims.wallfollow.sensor_schedule(n_steps, dt, sensor_hz, mode) (sensor_hz refreshes per virtual "
            "second, mode 'simbad' or 'even'; 'even' at sensor_hz = 1 / (sensor_period * dt) is the old rule) "
            "and pass it as rollout(..., sensor_mask=...)"
        )
    unknown = sorted(set(overrides) - set(DEFAULTS))
    if unknown:
        raise SimParamsError(f"unknown simulator parameter(s) {unknown}; known: {list(DEFAULTS)}")
    values = dict(DEFAULTS)
    if "wander_penalty" in overrides and "stationary_penalty" not in overrides:
        values["stationary_penalty"] = overrides["wander_penalty"]
    values.update(overrides)
    for name, value in values.items():
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise SimParamsError(name, f"{name} must be a real number, got {value!r}") from None
        low, inclusive = _BOUNDS[name]
        if math.isnan(v) or (math.isinf(v) and name != "max_wheel_speed"):
            raise SimParamsError(name, f"{name} must be finite, got {value!r}")
        if v < low or (v == low and not inclusive):
            rel = ">=" if inclusive else ">"
            raise SimParamsError(name, f"{name} must be {rel} {low}, got {value!r}")
        if name == "radius" and v >= 0.5:
            # The start pose is a cell centre, and the collision test assumes
            # the robot stands clear: the disc must fit in a 1 m cell.
            raise SimParamsError(f"radius must be < 0.5 (the robot must fit in a 1 m cell), got {value!r}")
        values[name] = v
    return SimParams(**{k: jnp.asarray(v, jnp.float32) for k, v in values.items()})


def wrap_angle(theta):
    """Angle to ``[-pi, pi]``, keeping float32 headings precise over long runs."""
    two_pi = 2.0 * math.pi
    return theta - two_pi * jnp.round(theta / two_pi)


def drive(x, y, theta, v_left, v_right, dt, wheel_distance, sin_cos_theta=None):
    """Predicted pose after one step of simbad's differential drive.

    docs/design.md: ``phi = omega dt`` with ``omega = (vr - vl) / l``,
    ``v = (vl + vr) / 2``; body-frame displacement
    ``dx = v dt sin(phi)/phi``, ``dy = v dt (1 - cos phi)/phi``,
    ``dtheta = phi``.  With ``h = phi / 2`` both are
    ``v dt sinc(h) (cos h, sin h)``, so the displacement is a chord of length
    ``v dt sinc(h)`` in direction ``theta + h``: no ``1 - cos`` cancellation,
    and only ``h = 0`` needs a series (``sinc(h) -> 1 - h^2/6``).

    Args are f32 scalars (metres, radians, m/s, seconds, metres);
    ``sin_cos_theta`` optionally passes ``(sin, cos)`` of the heading when the
    caller has them (the sensors need them too).  Returns ``(x1, y1,
    theta1)``, the heading wrapped to ``[-pi, pi]``; non-finite speeds give
    non-finite poses, which the caller treats as blocked.
    """
    v = 0.5 * (v_left + v_right)
    h = 0.5 * dt * (v_right - v_left) / wheel_distance
    sin_h, cos_h = sincos(h)
    small = jnp.abs(h) < 1e-3
    sinc = jnp.where(small, 1.0 - h * h / 6.0, sin_h / jnp.where(small, 1.0, h))
    length = v * dt * sinc
    sin_t, cos_t = sincos(theta) if sin_cos_theta is None else sin_cos_theta
    # Chord direction theta + h by the angle-sum identities: no third sincos.
    x1 = x + length * (cos_t * cos_h - sin_t * sin_h)
    y1 = y + length * (sin_t * cos_h + cos_t * sin_h)
    theta1 = wrap_angle(theta + 2.0 * h)
    return x1, y1, theta1
