"""A hand-written right-wall follower: proof that the rooms are solvable.

docs/design.md: a few lines of sensor logic, wheel speeds
within +-2 m/s (the range of the paper's ramp networks, equation (5)), that
reaches the maximum fitness of Table I (72, 76) in both built-in rooms within
50 virtual seconds.  The same logic runs on ``jax.numpy`` (a traceable
controller for ``rollout``) and on ``numpy`` in float64 (for the reference).

The logic: steer on the curvature of the path, not the turn rate, so that
scaling the top speed keeps the path (only the time changes).  The distance
to the right wall is the nearer of R and FR projected on the wall's normal,
the heading error the difference of FR and BR projected the same way; a
proportional law on both bends the path right (too far, or a wall that ends
at a convex corner) or left (too close, or a wall ahead at a concave
corner).  A wall ahead (F) also slows the robot and turns it left on the
spot.  Gains from a random search (``benchmarks/follower_gains.py``) for the fastest run that
still succeeds under +-7% perturbations of every gain in both rooms.

``python -m sims.wallfollow.follower`` prints the steps to the maximum and
the best coverage at top speeds of 1.0 and 1.5 m/s.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

# Gains: top speed (m/s); target distance from the robot's centre to the
# right wall (m); curvature per metre of distance error (1/m^2); curvature
# per metre of heading error, FR minus BR projected on the wall normal
# (1/m^2); curvature limit (1/m); front reading where slowing and turning
# starts (m); left turn rate at a blocked front (rad/s).
GAIN_NAMES = ("speed", "target", "k_side", "k_heading", "kappa_max", "front", "turn_rate")
DEFAULT_GAINS = (2.0, 0.72, 10.0, 2.0, 2.5, 1.3, 10.0)

_C45 = math.cos(math.pi / 4)


def wall_follower(gains, readings, xp=jnp, radius=0.3, wheel_distance=0.3):
    """(2,) ``(v_left, v_right)`` m/s from (8,) readings; ``gains`` (7,) as
    ``GAIN_NAMES``.  Both wheels stay within ``[-speed, speed]``."""
    speed, target, k_side, k_heading, kappa_max, front_d, turn_rate = (gains[i] for i in range(7))
    f, r, br, fr = readings[0], readings[6], readings[5], readings[7]
    # Centre-to-wall distances; the diagonal rays see a parallel wall at
    # the same normal distance, and FR < BR means heading into the wall
    # (or a wall ahead: a concave corner), FR > BR a wall that ends.
    d_fr, d_br = (fr + radius) * _C45, (br + radius) * _C45
    side = xp.minimum(r + radius, d_fr)
    kappa = xp.clip(k_side * (side - target) + k_heading * (d_fr - d_br), -kappa_max, kappa_max)
    block = xp.clip((front_d - f) / front_d, 0.0, 1.0)  # 0 free .. 1 touching
    v = speed * (1.0 - block)
    omega = -kappa * v + turn_rate * block  # kappa > 0 bends right
    half = 0.5 * wheel_distance * omega
    v_left, v_right = v - half, v + half
    scale = speed / xp.maximum(xp.maximum(xp.abs(v_left), xp.abs(v_right)), speed)
    return xp.stack([v_left * scale, v_right * scale])


def wall_follower_numpy(gains=DEFAULT_GAINS):
    """The same controller as a float64 NumPy callable for ``reference.run``."""
    g = np.asarray(gains, np.float64)
    return lambda readings: wall_follower(g, np.asarray(readings, np.float64), xp=np)


def default_gains(speed: float | None = None) -> jnp.ndarray:
    g = list(DEFAULT_GAINS)
    if speed is not None:
        g[0] = speed
    return jnp.asarray(g, jnp.float32)


# ---------------------------------------------------------------------------
# Measurements: time to the maximum, best coverage at a lower top speed.

# Search box for the gains other than the speed (the default lies inside).
GAIN_LOW = (None, 0.45, 1.0, 0.0, 1.0, 0.3, 3.0)
GAIN_HIGH = (None, 0.95, 16.0, 10.0, 5.0, 1.6, 13.3)


def _controller(gains, readings):
    return wall_follower(gains, readings)


def steps_to_max(room, gains=DEFAULT_GAINS, params=None, n_steps: int = 1000):
    """Steps until the follower first reaches ``room.max_fitness`` (Table I),
    or None; with the final fitness.  One jitted rollout with its trace."""
    from .robot import sim_params
    from .simulate import rollout_batch

    params = sim_params() if params is None else params
    out = rollout_batch(
        _controller, jnp.asarray([gains], jnp.float32), room.arrays(None), params, n_steps=n_steps, trajectory=True
    )
    trace = np.asarray(out.fitness_trace[0])
    hit = np.nonzero(trace >= room.max_fitness)[0]
    return (int(hit[0]) if len(hit) else None), float(out.fitness[0])
