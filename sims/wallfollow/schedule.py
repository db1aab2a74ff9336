"""When the IR readings refresh: a host-side bool mask over the steps.

The rollout and the reference read the readings from a per-step mask
(``True`` = fresh readings at that step, else the previous ones are held),
built here on the host in float64 and passed to ``rollout(...,
sensor_mask=...)`` / ``reference.run(..., sensor_mask=...)``.  Only the
mask's shape is static, so one compiled rollout serves every schedule of
the same length.

Modes (``hz`` refreshes per virtual second, ``dt`` seconds per step):

- ``"simbad"``: simbad 1.4's rule (20 frames per virtual second; a sensor
  belt with an update rate).  A float64 accumulator starts at 0; in each
  frame ``acc += dt``; the sensor refreshes when it is the first frame or
  ``acc > 1/hz``, and only then ``acc -= 1/hz``.  At ``dt = 0.05`` s and
  3 Hz this refreshes in frames 0, 13, 20, 26, 33, 40, 46, ..., 149 times
  in 1000 frames (the same rule in float32 gives 150: the accumulator's
  rounding decides the ties at 1.0 s, 2.0 s, ..., hence the host-side
  float64).
- ``"even"``: evenly, every ``1 / (hz dt)`` steps: refresh at step ``k``
  when ``k == 0`` or ``floor(k r) > floor((k - 1) r)``, with
  ``r = hz dt`` computed exactly from the decimals that ``dt`` and ``hz``
  print as (``Fraction(repr(x))``: 0.05 is 1/20).  At 0.05 s and 3 Hz:
  steps 0, 7, 14, 20, 27, 34, 40, ..., 150 times in 1000 steps: the rule
  of a fixed refresh period of ``1 / (hz dt)`` steps.

``hz="every_step"`` (or ``None``) refreshes at every step in either mode
(the default of the simulator; ``rollout(sensor_mask=None)`` is the same
run without a mask).  ``hz >= 1 / dt`` also refreshes at every step.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

MODES = ("simbad", "even")
EVERY_STEP = "every_step"


def _exact(x: float) -> Fraction:
    return Fraction(repr(float(x)))


def sensor_schedule(
    n_steps: int, dt: float = 0.05, hz: float | str | None = EVERY_STEP, mode: str = "simbad"
) -> np.ndarray:
    """``(n_steps,)`` bool numpy mask, ``True`` where the readings refresh.

    ``hz``: refreshes per virtual second (a positive real), or
    ``"every_step"`` / ``None``; ``mode``: ``"simbad"`` or ``"even"`` (see
    the module docstring).  Raises ``ValueError`` for invalid arguments.
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise ValueError(f"n_steps must be a non-negative integer, got {n_steps!r}")
    if mode not in MODES:
        raise ValueError(f"sensor schedule mode must be one of {MODES}, got {mode!r}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a real number, got {dt!r}") from None
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    n = int(n_steps)
    if hz is None or (isinstance(hz, str) and hz == EVERY_STEP):
        return np.ones(n, bool)
    if isinstance(hz, (str, bool)):
        raise ValueError(f"sensor hz must be a positive real number or {EVERY_STEP!r}, got {hz!r}")
    try:
        hz = float(hz)
    except (TypeError, ValueError):
        raise ValueError(f"sensor hz must be a positive real number or {EVERY_STEP!r}, got {hz!r}") from None
    if not (math.isfinite(hz) and hz > 0.0):
        raise ValueError(f"sensor hz must be finite and > 0, got {hz!r}")
    out = np.zeros(n, bool)
    if mode == "simbad":
        period = 1.0 / hz  # float64 throughout, as in simbad
        acc, first = 0.0, True
        for k in range(n):
            acc += dt
            if first or acc > period:
                out[k] = True
                acc -= period
            first = False
        return out
    r = _exact(dt) * _exact(hz)
    for k in range(n):
        out[k] = k == 0 or math.floor(k * r) > math.floor((k - 1) * r)
    return out
