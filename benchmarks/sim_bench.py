"""Benchmark: robot-steps per second of the batched JAX rollout vs the NumPy reference.

``python -m benchmarks.sim_bench`` times a 2000-robot (100 controllers x 20
runs, the paper's Table III population times its 20 runs) 1000-step (50
virtual seconds) rollout in each built-in room with a small fixed
controller, and the float64 NumPy reference (``reference.py``) on a few
robots, and prints compile time, run time, robot-steps/s and the ratio.

Controllers: ``mlp`` (8-4-2 tanh network, outputs scaled to +-2 m/s, random
weights per robot: the size of a GEP-NN gene pair) and ``follower`` (the
hand-written wall follower, gains jittered per robot).  Options select the
levers compared in docs/performance.md: batch size, ``--max-segments``
(16 = padded to stack both rooms, 0 = tight), ``--unroll``.

Timings on a shared machine vary by tens of percent with the other
processes: the best of ``--repeats`` runs is reported with the median, and
the load average is printed.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from sims.wallfollow import load_room, reference
from sims.wallfollow.follower import DEFAULT_GAINS, wall_follower, wall_follower_numpy
from sims.wallfollow.robot import sim_params
from sims.wallfollow.simulate import rollout

HIDDEN = 4


def mlp(w, readings, xp=jnp):
    """8-4-2 tanh network, outputs ``2 tanh(.)`` m/s; ``w = (w1 (4, 8), b1
    (4,), w2 (2, 4), b2 (2,))`` (a pytree, because slicing one flat vector
    every step is slower)."""
    w1, b1, w2, b2 = w
    return 2.0 * xp.tanh(w2 @ xp.tanh(w1 @ readings + b1) + b2)


def _follower(g, readings):
    return wall_follower(g, readings)


CONTROLLERS = {"mlp": mlp, "follower": _follower}


def controller_states(kind: str, n: int, seed: int = 0):
    """Per-robot controller states with a leading axis of ``n``."""
    rng = np.random.default_rng(seed)
    if kind == "mlp":
        shapes = [(HIDDEN, 8), (HIDDEN,), (2, HIDDEN), (2,)]
        return tuple((0.5 * rng.standard_normal((n,) + s)).astype(np.float32) for s in shapes)
    jitter = rng.uniform(0.95, 1.05, size=(n, len(DEFAULT_GAINS)))
    jitter[:, 0] = 1.0
    return (np.asarray(DEFAULT_GAINS) * jitter).astype(np.float32)


def numpy_controller(kind: str, state):
    if kind == "mlp":
        s = tuple(np.asarray(a, np.float64) for a in state)
        return lambda r: mlp(s, r, xp=np)
    return wall_follower_numpy(np.asarray(state, np.float64))


@functools.partial(jax.jit, static_argnames=("controller", "n_steps", "unroll"))
def _batched(controller, states, room, params, n_steps, unroll):
    run = functools.partial(rollout, controller, n_steps=n_steps, unroll=unroll)
    return jax.vmap(run, in_axes=(0, None, None))(states, room, params)


def time_jax(room, kind: str, n_robots: int, n_steps: int, max_segments, unroll: int, repeats: int):
    """``(compile_s, best_s, median_s, mean_fitness)`` for one batched rollout."""
    params = sim_params()
    arrays = room.arrays(max_segments)
    states = jax.tree.map(jnp.asarray, controller_states(kind, n_robots))
    t0 = time.perf_counter()
    compiled = _batched.lower(CONTROLLERS[kind], states, arrays, params, n_steps, unroll).compile()
    compile_s = time.perf_counter() - t0
    out = compiled(states, arrays, params)
    out.fitness.block_until_ready()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        compiled(states, arrays, params).fitness.block_until_ready()
        times.append(time.perf_counter() - t0)
    return compile_s, min(times), float(np.median(times)), float(np.mean(np.asarray(out.fitness)))


def time_reference(room, kind: str, n_robots: int, n_steps: int):
    """Robot-steps/s of ``reference.run`` over ``n_robots`` full runs."""
    states = controller_states(kind, n_robots)
    t0 = time.perf_counter()
    for i in range(n_robots):
        reference.run(room, numpy_controller(kind, jax.tree.map(lambda a: a[i], states)), n_steps)  # noqa: B023
    return n_robots * n_steps / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--controller", choices=["mlp", "follower", "both"], default="both")
    ap.add_argument("--rooms", default="env1,env2")
    ap.add_argument("--max-segments", type=int, default=16, help="wall slots (16 stacks both rooms; 0 = tight)")
    ap.add_argument("--unroll", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref-robots", type=int, default=3)
    args = ap.parse_args(argv)
    max_segments = args.max_segments or None
    kinds = ["mlp", "follower"] if args.controller == "both" else [args.controller]
    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} cpus, "
        f"load average {os.getloadavg()[0]:.1f}; {args.robots} robots x {args.steps} steps, "
        f"max_segments={max_segments}, unroll={args.unroll}"
    )
    for name in args.rooms.split(","):
        room = load_room(name)
        for kind in kinds:
            compile_s, best, median, mean_fit = time_jax(
                room, kind, args.robots, args.steps, max_segments, args.unroll, args.repeats
            )
            rate = args.robots * args.steps / best
            ref_rate = time_reference(room, kind, args.ref_robots, args.steps) if args.ref_robots else float("nan")
            print(
                f"{name} {kind:8s} compile {compile_s:5.2f} s  run {best:.3f} s (median {median:.3f})  "
                f"{rate / 1e6:6.2f}M robot-steps/s   reference {ref_rate / 1e3:6.2f}k/s   "
                f"ratio {rate / ref_rate:7.0f}x   mean fitness {mean_fit:.1f}"
            )


if __name__ == "__main__":
    main()
