"""Time before the first generation against the head length.

``python -m benchmarks.head_compile [--heads 4 8 16 32] [--population 100]``
runs ``gepjax.sweep`` on ``configs/gepnn-ramp.toml`` (env2, 20 runs, 4
generations in chunks of 2) twice per head in one process and prints the
first call (compile + run), the second call (run only), their difference
(the time before the first generation), and robot-steps per second of the
second call.
"""

from __future__ import annotations

import argparse
import os
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def measure(head: int, population: int = 100, runs: int = 20, generations: int = 4, chunk: int = 2,
            room: str = "env2") -> dict:
    """First and second call of ``gepjax.sweep`` for one head length."""
    import gepjax

    cfg = os.path.join(ROOT, "configs", "gepnn-ramp.toml")
    sets = [f"head={head}", f"rooms=['{room}']", f"runs={runs}", f"population={population}",
            f"generations={generations}", f"chunk={chunk}"]
    times = []
    for _ in range(2):
        t = time.perf_counter()
        gepjax.sweep(cfg, overrides=sets, progress=False)
        times.append(time.perf_counter() - t)
    steps = population * runs * generations * 1000
    return {"head": head, "population": population, "first_s": round(times[0], 2), "second_s": round(times[1], 3),
            "before_first_generation_s": round(times[0] - times[1], 2),
            "robot_steps_per_s": round(steps / times[1])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heads", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--cpu-devices", type=int, default=min(2, os.cpu_count() or 1),
                    help="host devices (as the CLI)")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_num_cpu_devices", args.cpu_devices)
    print(f"{'head':>4s} {'first s':>8s} {'second s':>9s} {'compile s':>9s} {'Msteps/s':>9s}")
    for h in args.heads:
        r = measure(h, args.population)
        print(f"{h:4d} {r['first_s']:8.1f} {r['second_s']:9.2f} {r['before_first_generation_s']:9.1f} "
              f"{r['robot_steps_per_s'] / 1e6:9.2f}", flush=True)


if __name__ == "__main__":
    main()
