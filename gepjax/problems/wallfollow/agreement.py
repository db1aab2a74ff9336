"""Exported controllers replayed in the float64 reference simulator.

A results folder records each run's best fitness as the JAX simulator (float32)
measured it.  :func:`replay` drives the run's exported controller (the JSON
document of ``gepjax export``, evaluated by its own NumPy code) through
``sims.wallfollow.reference``, the plain float64 simulator that shares no code
with the JAX one, and compares the fitness of equation (8).  Where they
differ it names the first step at which the two trajectories part by more
than ``PART_M`` (1e-4 m) and the cause, the first discrete event at or after
that step and before the paths are ``APART_M`` (1 cm) apart:

- ``"a collision"``: one simulator blocks the step and the other does not;
- ``"an activation threshold"``: a node's pre-activation lies within
  ``THRESHOLD_MARGIN`` of a discontinuity (the ramp's +-eps, a step
  threshold, an IFLTE tie, the division guard) for the reference's readings,
  so float32 and float64 readings can fall on either side;
- ``"a ray along an edge"``: a reading jumps by more than 1 cm when the pose
  moves by 1e-4 m (a ray grazing a corner or running along a wall);
- ``"a cell boundary"``: the trajectories agree within 1e-4 m, but a pose
  lies on the other side of a cell boundary, so a different set of cells is
  visited;
- ``"float32 drift"``: none of these; rounding differences grew smoothly.

``python -m gepjax.problems.wallfollow.agreement RESULTS_DIR [--variants ...]``
prints the count and one line per mismatch.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

PART_M = 1e-4
APART_M = 1e-2
THRESHOLD_MARGIN = 1e-4
RAY_JUMP_M = 1e-2

CAUSES = ("a collision", "an activation threshold", "a ray along an edge", "a cell boundary", "float32 drift")


@dataclasses.dataclass
class Replay:
    """One controller in the reference: ``fitness`` (float64 simulator),
    ``recorded`` (the results folder's), and for a mismatch
    ``parted_step`` (first step with the paths more than 1e-4 m apart, or
    None), ``cause`` (one of :data:`CAUSES`) and ``cause_step``."""

    label: str
    room: str
    fitness: float
    recorded: float
    parted_step: int | None = None
    cause: str | None = None
    cause_step: int | None = None

    @property
    def agrees(self) -> bool:
        return self.fitness == self.recorded

    def line(self) -> str:
        if self.agrees:
            return f"{self.label}: {self.fitness:g} in both"
        part = (
            "the trajectories stay within 1e-4 m"
            if self.parted_step is None
            else f"the trajectories part by more than 1e-4 m first at step {self.parted_step}"
        )
        return (
            f"{self.label}: reference {self.fitness:g}, recorded {self.recorded:g}; {part}; cause: {self.cause} "
            f"at step {self.cause_step}"
        )


def _reference_params(sim: dict):
    from sims.wallfollow.reference import ReferenceParams

    return ReferenceParams(
        dt=sim["dt"],
        radius=sim["radius"],
        wheel_distance=sim["wheel_distance"],
        sensor_range=sim["sensor_range"],
        collision_penalty=sim["collision_penalty"],
        wander_penalty=sim["wander_penalty"],
        stationary_penalty=sim["stationary_penalty"],
        max_wheel_speed=math.inf if sim["max_wheel_speed"] is None else sim["max_wheel_speed"],
    )


def _reading_jumps(room, pose, p) -> bool:
    from sims.wallfollow.reference import sense

    base = sense(room, pose, p)
    for i in range(3):
        for d in (-PART_M, PART_M):
            q = list(pose)
            q[i] += d
            if np.max(np.abs(sense(room, tuple(q), p) - base)) > RAY_JUMP_M:
                return True
    return False


def replay(doc: dict, room_name: str, label: str = "") -> Replay:
    """Replay one exported controller document in ``room_name`` (a built-in
    room or a map file) in the float64 reference (module docstring).

    Args:
        doc: a controller document (``gepjax export``'s JSON).
        room_name: the room it was evolved in.
        label: a name for the messages (e.g. ``"gepnn-ramp/env2/run 5"``).

    Returns:
        A :class:`Replay`.
    """
    from gepjax.errors import UserError
    from gepjax.experiments import export
    from sims.wallfollow import SimError, load_room, reference
    from sims.wallfollow.schedule import sensor_schedule

    sim = doc["simulator"]
    if sim.get("sensor_noise", 0.0) or sim.get("motor_noise", 0.0):
        raise ValueError("replay compares noise-free rollouts; this controller was evolved under noise")
    ctrl = export.Controller(doc)
    n = sim["n_steps"]
    p = _reference_params(sim)
    try:
        room = load_room(room_name)
    except SimError as e:
        raise UserError("room", str(e)) from None
    mask = sensor_schedule(n, sim["dt"], sim["sensor_hz"], sim["sensor_schedule"])
    readings: list[np.ndarray] = []

    def logged(r):
        readings.append(np.array(r))
        return ctrl(r)

    ref = reference.run(room, logged, n, p, sensor_mask=mask, collision=sim["collision"])
    recorded = float(doc["provenance"]["fitness"])
    out = Replay(label, room_name, float(ref.fitness), recorded)
    if out.agrees:
        return out
    from gepjax.experiments.evaluate import evaluate

    jx = np.asarray(evaluate(ctrl, [room_name], trajectories=True).rollouts.trajectory[0, 0, 0], np.float64)
    rt = ref.trajectory
    gap = np.hypot(rt[:, 0] - jx[:, 0], rt[:, 1] - jx[:, 1])
    parted = np.flatnonzero(gap > PART_M)
    apart = np.flatnonzero(gap > APART_M)
    out.parted_step = int(parted[0]) if len(parted) else None
    end = int(apart[0]) if len(apart) else n
    ref_blocked = np.diff(ref.collisions_trace) > 0
    jax_still = np.all(jx[1:] == jx[:-1], axis=1)
    ref_moved = np.hypot(*(rt[1:, :2] - rt[:-1, :2]).T) > 1e-9
    one_blocks = (ref_blocked & ~jax_still) | (~ref_blocked & ref_moved & jax_still)
    first = max((out.parted_step or 1) - 1, 0) if len(parted) else 0
    for k in range(first, min(end, n)):  # step k moves pose k to pose k + 1
        if one_blocks[k]:
            out.cause, out.cause_step = CAUSES[0], k
            return out
        _, margin = export.run_network(doc, readings[k], margins=True)
        if margin < THRESHOLD_MARGIN:
            out.cause, out.cause_step = CAUSES[1], k
            return out
        if len(parted) and _reading_jumps(room, tuple(rt[k]), p):
            out.cause, out.cause_step = CAUSES[2], k
            return out
    if not len(parted):
        cells = [k for k in range(n + 1) if room.cell_of(rt[k, 0], rt[k, 1]) != room.cell_of(jx[k, 0], jx[k, 1])]
        if cells:
            out.cause, out.cause_step = CAUSES[3], cells[0]
            return out
    out.cause, out.cause_step = CAUSES[4], out.parted_step
    return out


def replay_folder(results_dir, variants=None) -> list[Replay]:
    """:func:`replay` of every run's best controller of a results folder
    (``variants``: labels to keep; default all)."""
    from gepjax.experiments import export

    folder = export.ResultsFolder(results_dir)
    res = folder.result
    out = []
    for v, label in enumerate(res.variants):
        if variants and label not in variants:
            continue
        arrays = folder.arrays(label)
        for r, room in enumerate(res.rooms):
            for k in range(res.n_runs):
                out.append(replay(folder.document(v, r, k, arrays), room, f"{label}/{room}/run {k}"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m gepjax.problems.wallfollow.agreement",
        description="replay every run's best controller in the float64 reference",
    )
    ap.add_argument("results_dir")
    ap.add_argument("--variants", nargs="+", default=None, help="variant labels (default: all)")
    args = ap.parse_args(argv)
    from gepjax.errors import UserError

    try:
        replays = replay_folder(args.results_dir, args.variants)
    except UserError as e:
        print(f"gepjax: {e}", file=sys.stderr)
        return 2
    bad = [r for r in replays if not r.agrees]
    print(
        f"{len(replays) - len(bad)} of {len(replays)} controllers reproduce their recorded fitness in the float64 "
        "reference simulator"
    )
    for c in CAUSES:
        n = sum(r.cause == c for r in bad)
        if n:
            print(f"  {n} mismatch(es): {c}")
    for r in bad:
        print("  " + r.line())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
