"""What a checkpoint costs a sweep, per save: synchronous saves against
orbax's asynchronous ones (the sweep's), which write while the next chunk
computes.

``python -m benchmarks.checkpoint_cost CONFIG [--set KEY=VALUE ...] [--rounds 2]``

In one process: a warm-up sweep compiles; then ``rounds`` rounds of three
sweeps, in turn: without checkpoints, with synchronous saves, with
asynchronous saves, each into a fresh folder (the ``--set`` overrides must
make ``checkpoint_every`` > 0 and a multiple of ``chunk``).  Per mode, the
best round's wall (``wall_s``) and, per save, the wall it adds to the sweep
without checkpoints and the seconds the sweep's thread is blocked in
``GroupCheckpoints.save`` and ``close`` (which waits for the last
background save).  The paper's setting and XOR by the thousand:

    python -m benchmarks.checkpoint_cost configs/table4.toml --set generations=20 --set chunk=5 --set checkpoint_every=5
    python -m benchmarks.checkpoint_cost configs/xor.toml --set runs=10000 --set chunk=10 --set checkpoint_every=10
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time

import jax


def _timed(ckpt, blocked: list, saves: list):
    """Wrap GroupCheckpoints.save and close to add their seconds to ``blocked``."""
    save, close = ckpt.GroupCheckpoints.save, ckpt.GroupCheckpoints.close

    def timed_save(self, *a, **k):
        t = time.perf_counter()
        try:
            return save(self, *a, **k)
        finally:
            blocked[0] += time.perf_counter() - t
            saves[0] += 1

    def timed_close(self):
        t = time.perf_counter()
        try:
            return close(self)
        finally:
            blocked[0] += time.perf_counter() - t

    ckpt.GroupCheckpoints.save, ckpt.GroupCheckpoints.close = timed_save, timed_close


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    jax.config.update("jax_num_cpu_devices", min(2, os.cpu_count() or 1))  # as the command line does
    from gepjax.experiments import checkpoint as ckpt
    from gepjax.experiments import sweep as sweeps

    cfg = sweeps.resolve(args.config, args.overrides)
    blocked, saves = [0.0], [0]
    _timed(ckpt, blocked, saves)
    init = ckpt.GroupCheckpoints.__init__
    sweeps.sweep(cfg.replace(checkpoint_every=0), progress=False)  # compiles
    best: dict[str, dict] = {}
    for _ in range(args.rounds):
        for mode in ("none", "sync", "async"):
            folder = tempfile.mkdtemp()
            ckpt.GroupCheckpoints.__init__ = lambda self, f, keep=2, async_save=False: init(
                self,
                f,
                keep,
                async_save=mode == "async",  # noqa: B023
            )
            blocked[0], saves[0] = 0.0, 0
            c = cfg.replace(checkpoint_every=0) if mode == "none" else cfg
            wall = sweeps.sweep(c, checkpoint_dir=folder, progress=False).meta["wall_s"]
            shutil.rmtree(folder, ignore_errors=True)
            if mode not in best or wall < best[mode]["wall_s"]:
                best[mode] = {"wall_s": wall, "saves": saves[0], "blocked_s": round(blocked[0], 3)}
    base = best["none"]["wall_s"]
    for mode in ("sync", "async"):
        b = best[mode]
        b["added_s_per_save"] = round((b["wall_s"] - base) / b["saves"], 3)
        b["blocked_s_per_save"] = round(b["blocked_s"] / b["saves"], 3)
    out = {
        "config": args.config,
        "overrides": args.overrides,
        "device": jax.devices()[0].device_kind,
        "devices": len(jax.devices()),
        "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M"),
        **best,
    }
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
