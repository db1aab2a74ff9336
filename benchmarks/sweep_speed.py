"""Seconds of ``gepjax.sweep`` at the paper's setting, for A/B runs of two commits.

``python -m benchmarks.sweep_speed LABEL`` runs ``configs/gepnn-ramp.toml``
and ``configs/mogep.toml`` of the current folder in env1 and env2 (100 individuals x 20 runs, 20
generations in one chunk), each three times in one process, and prints one
line: ``LABEL`` and, per config and room, the best wall and CPU seconds of
the last two calls (the first compiles).  Each call is 4e7 robot-steps.

To compare with another commit, check it out beside this one and alternate
the two in one shell, several rounds, nothing else running::

    git worktree add /tmp/old <commit>
    PY=$PWD/.venv/bin/python; B=$PWD/benchmarks/sweep_speed.py
    SP=$($PY -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
    for r in 1 2 3; do for t in /tmp/old $PWD; do
      (cd $t && PYTHONPATH=$t:$SP $PY -S $B $(basename $t))
    done; done

(``-S`` with the site-packages on ``PYTHONPATH``: the editable install would
otherwise import this checkout's ``gepjax`` in both.)  Commits before the
``gepjax.experiments`` package kept the sweep in ``gepjax.sweeps``; both are
found.
"""

from __future__ import annotations

import json
import os
import sys
import time


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    label = argv[0] if argv else "this"
    import jax

    jax.config.update("jax_num_cpu_devices", min(2, os.cpu_count() or 1))
    import gepjax

    try:
        from gepjax.experiments import sweep as sweeps
    except ImportError:  # older layout
        from gepjax import sweeps
    out = {}
    for name in ("gepnn-ramp", "mogep"):
        for room in ("env1", "env2"):
            cfg = sweeps.resolve(
                os.path.join("configs", f"{name}.toml"), [f"rooms=['{room}']", "generations=20", "chunk=20"]
            )
            best_w = best_c = float("inf")
            for i in range(3):
                t, c = time.perf_counter(), time.process_time()
                gepjax.sweep(cfg, progress=False)
                w, cpu = time.perf_counter() - t, time.process_time() - c
                if i:
                    best_w, best_c = min(best_w, w), min(best_c, cpu)
            out[f"{name}/{room}"] = {"wall_s": round(best_w, 3), "cpu_s": round(best_c, 3)}
    print(label, json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
