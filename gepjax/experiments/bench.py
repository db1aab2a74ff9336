"""``gepjax bench``: the speed of the paper's configs on this machine.

For GEP-NN ramp and moGEP in each room: compile time, seconds per generation
for 100 individuals x 20 runs x 1000 steps (the paper's generation, Table
III), robot-steps per second, the share of the rollout spent in sensing,
control, motion and bookkeeping (each part of the step timed alone in a
loop of the same length and batch, bookkeeping the rest), peak memory, the
devices, and the plain reference (the NumPy simulator of
``sims.wallfollow.reference`` driving the plain-Python Karva evaluator
``gepjax.testing.reference_evaluate``) on a sample of robots, with the ratio.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from gepjax.experiments import build
from gepjax.experiments import sweep as sweeps
from gepjax.genome import Population
from gepjax.program import decode

CONFIGS = ("gepnn-ramp", "mogep")
ROOMS = ("env1", "env2")


def _config(name: str, room: str, generations: int):
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "configs")
    path = os.path.join(root, f"{name}.toml")
    return sweeps.resolve(
        path, [f"rooms=['{room}']", "runs=20", "population=100", f"generations={generations}", f"chunk={generations}"]
    )


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_one(name: str, room: str, generations: int, reference_robots: int, do_ablation: bool) -> dict:
    cfg = _config(name, room, generations)
    variants = cfg.expand()
    mesh = sweeps.make_mesh()
    g = sweeps._prepare_group(variants, mesh.devices.size)
    c0 = variants[0].config
    st = sweeps._Static(c0.spec(), build.build_task(c0), c0.population, c0.elitism, c0.chunk, c0.lengths())
    init_fn, chunk_fn = sweeps._programs(st, mesh)
    params = sweeps._to_global(g.params, mesh)
    keys = sweeps._to_global(g.key_data, mesh)
    n = jnp.asarray(generations, jnp.int32)
    t = time.perf_counter()
    init_c = init_fn.lower(keys).compile()
    compile_init = time.perf_counter() - t
    states = init_c(keys)
    jax.block_until_ready(states)
    chunk_c, compile_chunk = sweeps._compiled_chunk(st, mesh, chunk_fn, states, params)
    t = time.perf_counter()
    states, (b, m) = chunk_c(states, params, n)
    jax.block_until_ready(b)
    gen_s = (time.perf_counter() - t) / generations
    robots = c0.population * c0.runs
    steps = robots * c0.problem.work(c0)
    out = {
        "config": name,
        "room": room,
        "robots_per_generation": robots,
        "steps_per_robot": c0.problem.work(c0),
        "generation_s": round(gen_s, 4),
        "robot_steps_per_s": round(steps / gen_s),
        "compile_s": round(compile_chunk, 2),
        "compile_init_s": round(compile_init, 2),
        "compile_chunk_s": round(compile_chunk, 2),
    }
    host = sweeps._to_host(states.population)
    genes = host.genes.reshape(robots, *host.genes.shape[2:])
    weights = host.weights.reshape(robots, *host.weights.shape[2:])
    ep = build.eval_params_of(c0)
    robot = c0.problem.hook("bench")
    robot = robot() if robot is not None else None
    if do_ablation and robot is not None:
        tp = build.instances(c0)[0].params
        progs = jax.vmap(decode, in_axes=(None, 0, None))(c0.spec(), Population(jnp.asarray(genes), jnp.asarray(weights)), ep)
        ab = robot.ablation(c0, progs, tp, sweeps.make_mesh())
        out["rollout_only_s"] = round(ab["rollout_s"], 4)
        out["share"] = ab["share"]
        out["part_s"] = ab["ablated_s"]
        out["evolution_overhead_share"] = round(max(0.0, 1 - ab["rollout_s"] / gen_s), 3)
    if robot is not None:
        ref = robot.reference_speed(c0, genes, weights, room, reference_robots, ep)
        out["reference_robot_steps_per_s"] = round(ref, 1)
        out["speedup_vs_reference"] = round(out["robot_steps_per_s"] / ref, 1)
    out["peak_rss_mb"] = round(_peak_rss_mb(), 1)
    return out


def machine() -> dict:
    devs = jax.devices()
    return {
        "node": platform.node(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "devices": len(devs),
        "device_kind": devs[0].device_kind,
        "platform": devs[0].platform,
        "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d"),
    }


def main(args) -> int:
    results = []
    info = machine()
    print(f"gepjax bench on {info['node']}: {info['devices']} x {info['device_kind']} ({info['platform']}), jax {info['jax']}")
    header = f"{'config':12s} {'room':5s} {'compile s':>9s} {'gen s':>7s} {'Msteps/s':>9s} {'ref steps/s':>11s} {'speedup':>8s} {'RSS MB':>7s}  shares"
    print(header)
    for name in CONFIGS:
        for room in ROOMS:
            r = bench_one(name, room, args.generations, args.reference_robots, not args.no_ablation)
            results.append(r)
            share = " ".join(f"{k} {v:.0%}" for k, v in r.get("share", {}).items())
            print(f"{name:12s} {room:5s} {r['compile_s']:9.1f} {r['generation_s']:7.3f} {r['robot_steps_per_s'] / 1e6:9.2f} "
                  f"{r['reference_robot_steps_per_s']:11.0f} {r['speedup_vs_reference']:8.0f} {r['peak_rss_mb']:7.0f}  {share}",
                  flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": info, "results": results}, f, indent=2)
        print(f"wrote {args.json}")
    return 0
