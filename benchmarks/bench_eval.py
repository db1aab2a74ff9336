"""Micro-benchmark of the evaluation hot path (``gepjax.program.apply``).

``python -m benchmarks.bench_eval [--programs 16000] [--steps 200]`` prints
evaluations per second of ``apply`` for a population of random programs, each
evaluated on its own input vector every step, as the robot simulator does:
GEP-NN (h=4, 2 genes, D/T/Q, 8 terminals, ramp) and moGEP (IFLTE, h=4, 2
genes, 8 terminals) - paper Table III.  Steps run inside one jitted
``lax.fori_loop``; the inputs change every step (so nothing is hoisted) at a
cost of a few flops, also reported alone as ``overhead``.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from gepjax import program as ev
from gepjax import activations as fn
from gepjax.genome import GenomeSpec, function_set, random_population

SENSORS = ("F", "FL", "L", "BL", "B", "BR", "R", "FR")


def specs() -> dict[str, GenomeSpec]:
    return {
        "GEP-NN h=4 2 genes D/T/Q": GenomeSpec(
            head=4, n_genes=2, functions=function_set("neural"), terminals=SENSORS, neural=True
        ),
        "moGEP IFLTE h=4 2 genes": GenomeSpec(head=4, n_genes=2, functions=function_set("iflte"), terminals=SENSORS),
    }


def _runner(spec: GenomeSpec, steps: int, with_apply: bool = True):
    def run(progs, x0):
        def body(t, carry):
            x, acc = carry
            # inputs move every step, like sensor readings (cost: 2 flops/input)
            x = x * 0.999 + 0.001
            if with_apply:
                out = jax.vmap(lambda p, xi: ev.apply(spec, p, xi))(progs, x)
            else:
                out = x[:, : spec.n_outputs]
            # consume the outputs as columns, as a simulator does with wheel speeds
            return x, tuple(a + out[:, g] for g, a in enumerate(acc))

        zeros = tuple(jnp.zeros(x0.shape[0], jnp.float32) for _ in range(spec.n_outputs))
        return jax.lax.fori_loop(0, steps, body, (x0, zeros))

    return jax.jit(run)


def bench(spec: GenomeSpec, n_programs: int, steps: int, repeats: int = 3):
    key = jax.random.key(0)
    pop = random_population(key, spec, n_programs)
    params = fn.eval_params("ramp", spec=spec)
    progs = ev.decode_population(spec, pop, params)
    x0 = jax.random.uniform(jax.random.key(1), (n_programs, spec.n_terminals), jnp.float32, 0.0, 1.5)
    out = {}
    for name, with_apply in (("apply", True), ("overhead", False)):
        f = _runner(spec, steps, with_apply)
        jax.block_until_ready(f(progs, x0))
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(f(progs, x0))
            best = min(best, time.perf_counter() - t0)
        out[name] = best
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--programs", type=int, default=16000)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args(argv)
    print(f"backend {jax.default_backend()}, {jax.device_count()} device(s); "
          f"{args.programs} programs x {args.steps} steps")
    for name, spec in specs().items():
        t = bench(spec, args.programs, args.steps)
        n = args.programs * args.steps
        net = max(t["apply"] - t["overhead"], 1e-12)
        print(f"{name:28s} {n / t['apply'] / 1e6:8.1f} M evals/s  "
              f"({t['apply'] / n * 1e9:6.2f} ns/eval; loop overhead {t['overhead'] / n * 1e9:5.2f} ns; "
              f"apply alone {n / net / 1e6:8.1f} M evals/s)")


if __name__ == "__main__":
    main()
