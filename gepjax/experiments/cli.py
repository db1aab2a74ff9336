"""The ``gepjax`` command: ``run``, ``sweep``, ``report``, ``bench``, ``demo``.

``gepjax sweep CONFIG [--set key=value ...] [--out DIR]`` runs every variant,
room and seeded run of a config (issue 4) and writes the results folder and
its report; ``gepjax run CONFIG`` is the same for a single-variant config.
Device set-up happens here, before JAX starts its backend: on a CPU the batch
is split over ``--cpu-devices`` host devices (default: one per core, at most
2 unless asked), and ``--coordinator/--num-processes/--process-id`` join a
multi-process run through JAX's own ``jax.distributed`` runtime.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pathlib
import sys
import time


# Modules that add subcommands: each defines ``add_cli(subparsers)``, whose
# parsers set ``fn`` (and the device defaults, as ``report`` does).
_PLUGINS: tuple[str, ...] = ()


def _setup_devices(args) -> None:
    import jax

    n = args.cpu_devices if args.cpu_devices is not None else min(2, os.cpu_count() or 1)
    try:
        jax.config.update("jax_num_cpu_devices", int(n))
    except RuntimeError:
        # JAX already started in this process (main() called from Python, a
        # notebook): keep the devices it has rather than fail.
        if args.cpu_devices is not None:
            raise
    if args.coordinator:
        if args.num_processes is None or args.process_id is None:
            sys.exit("gepjax: --coordinator needs --num-processes and --process-id")
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(args.coordinator, num_processes=args.num_processes, process_id=args.process_id)
    if args.compile_cache:
        jax.config.update("jax_compilation_cache_dir", str(pathlib.Path(args.compile_cache).absolute()))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def _device_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("devices")
    g.add_argument("--cpu-devices", type=int, default=None, help="host devices to split a CPU into (default: min(2, cores))")
    g.add_argument("--coordinator", default=None, help="HOST:PORT of process 0, for a multi-process run (jax.distributed)")
    g.add_argument("--num-processes", type=int, default=None)
    g.add_argument("--process-id", type=int, default=None)
    g.add_argument("--compile-cache", default=None, help="persistent XLA compilation cache folder")


def _cmd_sweep(args) -> int:
    from gepjax.experiments import sweep as sweeps
    from gepjax.experiments.config import ConfigError

    try:
        cfg = sweeps.resolve(args.config, args.set or ())
    except (ConfigError, FileNotFoundError) as e:
        sys.exit(f"gepjax: {e}")
    if args.command == "run" and len(cfg.expand()) > 1:
        sys.exit(f"gepjax run: {args.config} has {len(cfg.expand())} variants; use `gepjax sweep`")
    out = pathlib.Path(args.out) if args.out else pathlib.Path("results") / cfg.name
    ckpt = args.checkpoint_dir or (out / "checkpoints" if cfg.checkpoint_every else None)
    t0 = time.perf_counter()
    result = sweeps.sweep(cfg, out=out, progress=not args.quiet, checkpoint_dir=ckpt, report=not args.no_report)
    import jax

    if jax.process_index() == 0:
        print(result.success_table())
        print(f"\nwall time {time.perf_counter() - t0:.1f} s on {result.meta['device_kind']} x{len(result.meta['devices'])}"
              f" ({result.meta['programs']} compiled program(s)); results in {out}/")
    return 0


def _cmd_report(args) -> int:
    from gepjax.experiments import report

    paths = report.report(args.results_dir)
    for p in paths:
        print(p)
    return 0


def _cmd_bench(args) -> int:
    from gepjax.experiments import bench

    return bench.main(args)


def _cmd_demo(args) -> int:
    from gepjax.experiments import demo

    return demo.main(["--seed", str(args.seed), "--runs", str(args.runs)]) or 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="gepjax", description="Batched GEP / GEP-NN / moGEP in JAX")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, helptext in (("sweep", "run every variant x room x run of a config"), ("run", "run a single-variant config")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("config", help="a TOML config, e.g. configs/table4.toml")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config field (repeatable)")
        p.add_argument("--out", default=None, help="results folder (default results/<config name>)")
        p.add_argument("--checkpoint-dir", default=None, help="checkpoint folder (default <out>/checkpoints when checkpoint_every > 0)")
        p.add_argument("--no-report", action="store_true", help="skip tables, figures and statistics")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        _device_args(p)
        p.set_defaults(fn=_cmd_sweep)
    p = sub.add_parser("report", help="tables, figures and statistics of a results folder")
    p.add_argument("results_dir")
    p.set_defaults(fn=_cmd_report, cpu_devices=None, coordinator=None, compile_cache=None)
    p = sub.add_parser("bench", help="speed of the paper's configs on this machine")
    p.add_argument("--json", default=None, metavar="PATH", help="write the numbers as JSON")
    p.add_argument("--generations", type=int, default=2, help="timed generations per config and room")
    p.add_argument("--reference-robots", type=int, default=2, help="robots timed in the NumPy reference")
    p.add_argument("--no-ablation", action="store_true", help="skip the sensing/control/motion breakdown")
    _device_args(p)
    p.set_defaults(fn=_cmd_bench)
    p = sub.add_parser("demo", help="evolve XOR with GEP-NN step units (a few seconds)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=int, default=20)
    p.set_defaults(fn=_cmd_demo, cpu_devices=None, coordinator=None, compile_cache=None)
    for module in _PLUGINS:  # commands defined beside the code they run
        importlib.import_module(module).add_cli(sub)
    args = parser.parse_args(argv)
    _setup_devices(args)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
