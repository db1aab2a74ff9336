"""One big run over every device: the population split against one device.

``python -m benchmarks.population_shard [--population 20000] [--generations 4]``
runs ``gepjax.sweep`` on ``configs/gepnn-ramp.toml`` with one run in env2
(one program, one run: fewer runs than devices) twice per layout in one
process: on one device, and with the population split over every host
device (``shard="population"``).  It prints each layout's second call (the
first compiles) with the process's CPU time in it (CPU seconds over wall
seconds: how many cores the layout kept busy), the speed-up, and whether
the two results are identical (best and mean fitness per generation, best
chromosome).

glibc returns freed heap to the kernel, which zeroes the pages again on the
next allocation; to time without that, run it with the heap kept::

    MALLOC_TRIM_THRESHOLD_=-1 MALLOC_MMAP_THRESHOLD_=4294967296 python -m benchmarks.population_shard
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=20_000)
    ap.add_argument("--generations", type=int, default=4)
    ap.add_argument("--cpu-devices", type=int, default=min(2, os.cpu_count() or 1), help="host devices (as the CLI)")
    args = ap.parse_args(argv)
    import jax
    import numpy as np

    jax.config.update("jax_num_cpu_devices", args.cpu_devices)
    import gepjax
    from gepjax.experiments import sweep as sweeps
    from gepjax.experiments.bench import _config_path

    G = args.generations
    cfg = sweeps.resolve(
        _config_path("gepnn-ramp"),
        ["rooms=['env2']", "runs=1", f"population={args.population}", f"generations={G}", f"chunk={G}"],
    )
    steps = args.population * G * cfg.problem.work(cfg)
    out = {}
    for name, devices, shard in (
        ("1 device", jax.devices()[:1], "runs"),
        (f"{len(jax.devices())} devices", jax.devices(), "population"),
    ):
        times = []
        for _ in range(2):
            t, c = time.perf_counter(), time.process_time()
            res = gepjax.sweep(cfg, progress=False, devices=devices, shard=shard)
            times.append(time.perf_counter() - t)
            cpu = time.process_time() - c
        out[name] = (times, res)
        print(
            f"{name:10s} ({res.meta['shard'][0]:10s}): first call {times[0]:6.1f} s, second {times[1]:6.2f} s = "
            f"{steps / times[1] / 1e6:6.2f} M robot-steps/s, {cpu:6.2f} s CPU = {cpu / times[1]:.2f} cores busy",
            flush=True,
        )
    (t1, r1), (t2, r2) = out.values()
    same = (
        np.array_equal(r1.best_fitness, r2.best_fitness)
        and np.array_equal(r1.mean_fitness, r2.mean_fitness)
        and r1.best_karva == r2.best_karva
    )
    trim = "kept" if os.environ.get("MALLOC_TRIM_THRESHOLD_") == "-1" else "trimmed (glibc default)"
    print(f"speed-up {t1[1] / t2[1]:.2f}x; results identical: {same}; {os.cpu_count()} cores; heap {trim}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
