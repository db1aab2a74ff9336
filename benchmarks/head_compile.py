"""Time before the first generation against the head length.

``python -m benchmarks.head_compile [--heads 4 8 16 32] [--population 100] [--loop-head H]``
runs ``gepjax.sweep`` on ``configs/gepnn-ramp.toml`` (env2, 20 runs, 4
generations in chunks of 2) twice per head in one process and prints the
first call (compile + run), the second call (run only), their difference
(the time before the first generation), and robot-steps per second of the
second call (``gepjax.experiments.bench.time_to_first_generation``).
``--loop-head`` overrides ``gepjax.program.LOOP_HEAD``, the head length from
which the loop evaluator replaces the unrolled one.
"""

from __future__ import annotations

import argparse
import os


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heads", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument(
        "--loop-head",
        type=int,
        default=None,
        help="override gepjax.program.LOOP_HEAD (heads from which the loop evaluator is used)",
    )
    ap.add_argument("--cpu-devices", type=int, default=min(2, os.cpu_count() or 1), help="host devices (as the CLI)")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_num_cpu_devices", args.cpu_devices)
    from gepjax import program
    from gepjax.experiments.bench import time_to_first_generation

    if args.loop_head is not None:
        program.LOOP_HEAD = args.loop_head
    print(f"loop evaluator from head {program.LOOP_HEAD}")
    print(f"{'head':>4s} {'first s':>8s} {'second s':>9s} {'compile s':>9s} {'Msteps/s':>9s}")
    for h in args.heads:
        r = time_to_first_generation(
            "gepnn-ramp", ["rooms=['env2']", "runs=20", f"population={args.population}", f"head={h}"]
        )
        print(
            f"{h:4d} {r['first_s']:8.1f} {r['second_s']:9.2f} {r['before_first_generation_s']:9.1f} "
            f"{r['robot_steps_per_s'] / 1e6:9.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
