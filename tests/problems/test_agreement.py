"""The committed Table IV controllers in the float64 reference simulator
(``gepjax.problems.wallfollow.agreement``): each run's exported best
controller reproduces its recorded fitness, and a mismatch is named by the
step where the trajectories part and a discrete cause."""

from __future__ import annotations

import pathlib

import pytest

from gepjax.problems.wallfollow import agreement
from sims.wallfollow import load_room
from sims.wallfollow.reference import ReferenceParams

TABLE4 = pathlib.Path(__file__).resolve().parents[2] / "docs" / "results" / "table4"
DISCRETE = agreement.CAUSES[:4]


def _check(replays, most_bad):
    bad = [r for r in replays if not r.agrees]
    lines = "; ".join(r.line() for r in bad)
    assert len(bad) <= most_bad, f"{len(bad)} of {len(replays)} do not reproduce: {lines}"
    for r in bad:  # every mismatch is explained by one event, not left as drift
        assert r.cause in DISCRETE, lines
        assert r.cause_step is not None and 0 <= r.cause_step <= 1000


def test_table4_ramp_and_linear_controllers_reproduce_their_fitness():
    replays = agreement.replay_folder(TABLE4, ["gepnn-ramp", "gepnn-linear"])
    assert len(replays) == 80
    # 79 of 80 on the committed results: gepnn-linear/env2/run 5 grazes a
    # wall where float32 and float64 disagree on the collision (README).
    _check(replays, most_bad=1)


@pytest.mark.slow
def test_all_committed_table4_controllers_reproduce_their_fitness():
    replays = agreement.replay_folder(TABLE4)
    assert len(replays) == 200
    _check(replays, most_bad=10)


def test_a_ray_through_a_corner_is_a_reading_jump():
    room = load_room("env2")
    p = ReferenceParams()
    # env2's south protrusion is the wall block x 6..7, y 1..3.  From (4, 2)
    # heading east no ray comes near one of its corners.
    assert not agreement._reading_jumps(room, (4.0, 2.0, 0.0), p)
    # From (5.5, 2.5) the FL ray (45 degrees) runs exactly through its
    # corner (6, 3): 1e-4 m lower it ends on the block (0.41 m), higher it
    # passes over it (the 1.5 m range).
    assert agreement._reading_jumps(room, (5.5, 2.5, 0.0), p)
