"""No tunnelling: a step whose end pose is free but whose chord crosses a
one-cell protrusion is blocked (docs/design.md: the swept disc, not just
the predicted pose, is tested; simbad's predicted-pose test would let these
through)."""

import jax
import numpy as np
import pytest

from sims.wallfollow import load_room, sim_params, step_robot

ROOM = load_room("env2")
ARR = ROOM.arrays()
PARAMS = sim_params()
step = jax.jit(lambda x, y, t, vl, vr: step_robot(ARR, PARAMS, x, y, t, vl, vr))


@pytest.mark.parametrize("length", [1.6, 2.0, 3.0])
@pytest.mark.parametrize("y", [1.5, 2.5])
def test_jump_across_the_south_protrusion_is_blocked(length, y):
    # The protrusion fills x in [6, 7], y in [1, 3]; start left of it, heading east.
    x0 = 5.55
    assert ROOM.free[ROOM.shape[0] - 1 - int(y), int(x0 + length)], "the end cell is free"
    v = length / PARAMS.dt  # one step covers `length` metres
    x, yy, t, blocked = step(np.float32(x0), np.float32(y), np.float32(0.0), np.float32(v), np.float32(v))
    assert bool(blocked)
    assert (float(x), float(yy), float(t)) == pytest.approx((x0, y, 0.0))


def test_same_jump_in_open_space_is_taken():
    x, y, t, blocked = step(np.float32(8.0), np.float32(10.0), np.float32(0.0), np.float32(40.0), np.float32(40.0))
    assert not bool(blocked)
    assert float(x) == pytest.approx(10.0, abs=1e-4)
