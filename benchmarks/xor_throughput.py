"""Where a tiny task's run-generation goes: Ferreira's XOR by the thousand.

``python -m benchmarks.xor_throughput [--runs 10000] [--repeat 3]``

1. End to end: ``gepjax.sweep`` on ``configs/xor.toml`` (population 30, 50
   generations) with ``runs`` independent runs in one call, called twice in
   one process; the second call's runs per second is the throughput after
   compile.
2. Breakdown: each phase of a generation (``gepjax.evolve._step``) jitted
   alone over the same batch of runs, split over every device and in the
   same blocks of runs as the sweep (``gepjax.experiments.sweep._run_block``;
   ``runs`` rounded down to whole blocks), timed on a population evolved for
   a few generations: select
   (roulette, elites and the gather of the parents), vary (the ten
   operators, ``gepjax.operators.vary``), decode (``gepjax.program.decode``
   per individual), evaluate (the 4 fitness cases and the hits), bookkeeping
   (best so far, statistics), next to the whole generation and a 50-generation
   ``lax.scan`` of it (the sweep's chunk); host = sweep time minus that scan.
3. With ``--blocks RUNS ...``: only the scan, with a device's runs in blocks of
   each size (0: all at once), to choose the sweep's block.
4. With ``--operators``: ``vary`` with no operator, with each operator
   alone, and with all of them, on one device, all runs at once
   (microseconds per run): the
   part of vary that is the random draws (any single-individual operator
   makes the one draw for all of them) and what each operator adds.
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "configs", "xor.toml")


def _best_time(fn, *args, repeat: int = 3) -> float:
    from gepjax.experiments.bench import _best

    return _best(fn, *args, repeat=repeat)


def end_to_end(runs: int) -> dict:
    """Two calls of ``gepjax.sweep`` with ``runs`` runs; seconds of each."""
    import gepjax

    times = []
    for _ in range(2):
        t = time.perf_counter()
        gepjax.sweep(CONFIG, overrides=[f"runs={runs}"], progress=False)
        times.append(time.perf_counter() - t)
    return {"first_s": times[0], "second_s": times[1], "runs_per_s": runs / times[1]}


def breakdown(runs: int, repeat: int = 3, block: int | None = None, scan_only: bool = False) -> dict:
    """Seconds of each phase of one generation over ``runs`` runs, in
    blocks of ``block`` runs a device (default: the sweep's; 0: all at
    once); ``scan_only``: only the 50-generation scan."""
    from gepjax import _random, evolve
    from gepjax import selection as sel
    from gepjax.experiments import build
    from gepjax.experiments import sweep as sweeps
    from gepjax.operators import vary

    cfg = sweeps.resolve(CONFIG, [f"runs={runs}"])
    spec, task, pop_size, lengths = cfg.spec(), build.build_task(cfg), cfg.population, cfg.lengths()
    params1 = build.evolve_params(cfg, build.instances(cfg)[0].params)
    devs = jax.devices()
    if block is None:
        block = sweeps._run_block(runs, pop_size, len(devs), "runs")  # the sweep's blocks of runs
    n = runs - runs % (len(devs) * max(block, 1))
    mesh = Mesh(np.array(devs), ("b",))
    shard = NamedSharding(mesh, P("b"))
    params = jax.device_put(
        jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)).copy(), params1), shard
    )
    keys = jax.device_put(np.asarray(jax.random.key_data(evolve.run_keys(cfg.seed, n))), shard)

    def smap(f, n_in):  # a device's runs in the sweep's blocks, one after the other
        return jax.jit(
            jax.shard_map(
                sweeps.in_blocks(f, block), mesh=mesh, in_specs=(P("b"),) * n_in, out_specs=P("b"), check_vma=False
            )
        )

    init = smap(lambda k: evolve._init(jax.random.wrap_key_data(k), spec, pop_size), 1)
    step = smap(lambda s, p: evolve._step(s, spec, task, p, cfg.elitism, lengths)[0], 2)

    def scan_one(s, p):
        return jax.lax.scan(
            lambda c, _: evolve._step(c, spec, task, p, cfg.elitism, lengths), s, None, length=cfg.generations
        )[0]

    scan = smap(scan_one, 2)
    state = init(keys)
    for _ in range(3):  # an evaluated, evolved population
        state = step(state, params)
    jax.block_until_ready(state)
    if scan_only:
        t = _best_time(scan, state, params, repeat=repeat) / cfg.generations
        return {
            "runs": n,
            "block": block,
            "population": pop_size,
            "generations": cfg.generations,
            "seconds": {"scan": t},
        }

    def select(s, p):
        k = _random.split(s.key, 4)  # as evolve._step splits
        parents = sel.roulette(k[1], s.fitness, pop_size, p.selection)
        elite = sel.elite_indices(s.fitness, cfg.elitism)
        return jax.tree.map(lambda x: x[parents], s.population), elite

    def vary_(s, p):
        return vary(jax.random.split(s.key, 4)[2], s.population, spec, p.rates, lengths)

    def decode_(s, p):
        return evolve.express(spec, task, s.population, p.eval)

    def evaluate(s, p):
        return evolve.evaluate_fitness(spec, task, s.population, p, s.key)

    def book(s, p):
        out = evolve._update_best((s.best_genes, s.best_weights, s.best_fitness), s.population, s.fitness)
        return out, evolve._stats(s.fitness)

    progs = smap(decode_, 2)(state, params)
    jax.block_until_ready(progs)
    fit_only = smap(lambda pr, p: jnp.asarray(task.fitness(pr, None, p.task), jnp.float32), 2)
    out = {}
    for name, f in (
        ("select", select),
        ("vary", vary_),
        ("decode", decode_),
        ("evaluate", evaluate),
        ("bookkeeping", book),
    ):
        out[name] = _best_time(smap(f, 2), state, params, repeat=repeat)
    out["fitness_alone"] = _best_time(fit_only, progs, params, repeat=repeat)
    out["generation"] = _best_time(step, state, params, repeat=repeat)
    out["scan"] = _best_time(scan, state, params, repeat=repeat) / cfg.generations
    return {"runs": n, "block": block, "population": pop_size, "generations": cfg.generations, "seconds": out}


def operators(runs: int = 5000, repeat: int = 5) -> dict:
    """Microseconds per run of ``vary`` with only the named operators (the
    others skipped as :func:`gepjax.operators.vary` skips identities)."""
    from gepjax import evolve
    from gepjax import operators as ops
    from gepjax.experiments import build
    from gepjax.experiments.sweep import resolve

    cfg = resolve(CONFIG, [f"runs={runs}"])
    spec, lengths = cfg.spec(), cfg.lengths()
    rates = build.evolve_params(cfg, build.instances(cfg)[0].params).rates
    keys = evolve.run_keys(cfg.seed, runs)
    pops = jax.jit(jax.vmap(lambda k: evolve._init(k, spec, cfg.population).population))(keys)
    real = [n for n in ops.OPERATORS if not ops._is_noop(n, spec)]
    noop = ops._is_noop
    out = {}
    try:
        for label, only in [("none", ()), *[(n, (n,)) for n in real], ("all", tuple(real))]:
            ops._is_noop = lambda n, s, only=only: noop(n, s) or n not in only
            f = jax.jit(jax.vmap(lambda k, p: ops.vary(k, p, spec, rates, lengths))).lower(keys, pops).compile()
            out[label] = _best_time(f, keys, pops, repeat=repeat) / runs * 1e6
    finally:
        ops._is_noop = noop
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-sweep", action="store_true", help="skip the end-to-end sweep")
    ap.add_argument(
        "--blocks",
        type=int,
        nargs="+",
        default=None,
        metavar="RUNS",
        help="only time the 50-generation scan with a device's runs in blocks of RUNS (0: all at once)",
    )
    ap.add_argument(
        "--operators", action="store_true", help="only time vary per operator, on one device (no breakdown, no sweep)"
    )
    ap.add_argument(
        "--cpu-devices",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="host devices to split the runs over (as the CLI)",
    )
    args = ap.parse_args(argv)
    jax.config.update("jax_num_cpu_devices", 1 if args.operators else args.cpu_devices)
    if args.operators:
        us = operators(min(args.runs, 5000), max(args.repeat, 5))
        print(f"vary on one device, us per run (population 30): none {us['none']:.2f}, all {us['all']:.2f}")
        for k, v in us.items():
            if k not in ("none", "all"):
                print(f"  {k:20s} alone {v:6.2f}")
        return
    print(f"backend {jax.default_backend()}, {jax.device_count()} device(s); XOR, {args.runs} runs")
    if args.blocks:
        for blk in args.blocks:
            b = breakdown(args.runs, args.repeat, block=blk, scan_only=True)
            print(
                f"blocks of {blk:5d} runs a device ({b['runs']} runs): scan "
                f"{b['seconds']['scan'] / b['runs'] * 1e6:.2f} us/run-gen"
            )
        return
    b = breakdown(args.runs, args.repeat)
    s, G, rg = b["seconds"], b["generations"], b["runs"]
    print(f"breakdown over {rg} runs, in blocks of {b['block']} runs per device as the sweep (0: all at once)")
    print(f"{'phase':12s} {'ms/gen':>8s} {'us/run-gen':>11s} {'share':>6s}  (of one generation alone)")
    for k in ("select", "vary", "decode", "evaluate", "bookkeeping", "generation", "scan"):
        print(f"{k:12s} {s[k] * 1e3:8.2f} {s[k] / rg * 1e6:11.3f} {s[k] / s['generation']:6.0%}")
    print(f"(evaluate = decode + fitness; fitness alone {s['fitness_alone'] * 1e3:.2f} ms)")
    if not args.no_sweep:
        e = end_to_end(args.runs)
        host = e["second_s"] - s["scan"] * G * args.runs / rg
        print(
            f"sweep: first call {e['first_s']:.1f} s, second {e['second_s']:.2f} s = "
            f"{e['runs_per_s']:.0f} runs/s after compile; in-program {s['scan'] * G * args.runs / rg:.2f} s, "
            f"host {host:.2f} s"
        )


if __name__ == "__main__":
    main()
