"""Micro-benchmark of the evaluation hot path (``gepjax.program.apply``).

``python -m benchmarks.bench_eval [--programs 2000] [--steps 200] [--heads 4 8 16 32] [--both] [--sets GEP-NN]``
prints, per head length, the compile time and the nanoseconds per
evaluation and per head position of ``apply`` for a population of random
programs, each evaluated on its own input vector every step, as the robot
simulator does: GEP-NN (2 genes, D/T/Q, 8 terminals, Dt, ramp) and moGEP
(IFLTE, 2 genes, 8 terminals) - paper Table III with the head varied.  Steps
run inside one jitted ``lax.fori_loop``; the inputs change every step (so
nothing is hoisted) at a cost of a few flops, subtracted as ``overhead``
(the same loop without ``apply``).  The evaluator is the one
``gepjax.program`` picks for the head (``unrolled`` below
``program.LOOP_HEAD``, ``loop`` from it); ``--both`` times both at every
head.  Each variant is timed in rounds, interleaved, best of them: the
machine may be shared.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from gepjax import activations, program
from gepjax.genome import GenomeSpec, function_set, random_population

SENSORS = ("F", "FL", "L", "BL", "B", "BR", "R", "FR")


def specs(head: int) -> dict[str, GenomeSpec]:
    return {
        "GEP-NN": GenomeSpec(
            head=head,
            n_genes=2,
            functions=function_set("neural"),
            terminals=SENSORS,
            neural=True,
            has_dt=True,
            weight_array_size=100,
        ),
        "moGEP": GenomeSpec(head=head, n_genes=2, functions=function_set("iflte"), terminals=SENSORS),
    }


def _runner(spec: GenomeSpec, steps: int, with_apply: bool = True):
    def run(progs, x0):
        def body(t, carry):
            x, acc = carry
            # inputs move every step, like sensor readings (cost: 2 flops/input)
            x = x * 0.999 + 0.001
            if with_apply:
                out = jax.vmap(lambda p, xi: program.apply(spec, p, xi))(progs, x)
            else:
                out = x[:, : spec.n_outputs]
            # consume the outputs as columns, as a simulator does with wheel speeds
            return x, tuple(a + out[:, g] for g, a in enumerate(acc))

        zeros = tuple(jnp.zeros(x0.shape[0], jnp.float32) for _ in range(spec.n_outputs))
        return jax.lax.fori_loop(0, steps, body, (x0, zeros))

    return jax.jit(run)


def prepare(spec: GenomeSpec, n_programs: int, steps: int, loop: bool, with_apply: bool = True):
    """The compiled loop, its arguments and its compile time."""
    pop = random_population(jax.random.key(0), spec, n_programs)
    params = activations.eval_params("ramp", spec=spec)
    progs = jax.jit(jax.vmap(lambda ind: program._decode(spec, ind, params, loop)))(pop)
    x0 = jax.random.uniform(jax.random.key(1), (n_programs, spec.n_terminals), jnp.float32, 0.0, 1.5)
    t = time.perf_counter()
    compiled = _runner(spec, steps, with_apply).lower(progs, x0).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(compiled(progs, x0))
    return compiled, (progs, x0), compile_s


def measure(heads, n_programs: int, steps: int, both: bool = False, rounds: int = 5, sets=None) -> list[dict]:
    """Rows ``{set, head, evaluator, compile_s, ns_per_eval, ns_per_head_position}``."""
    cases = {}
    for h in heads:
        for name, spec in specs(h).items():
            if sets and name not in sets:
                continue
            for loop in (False, True) if both else (program.uses_loop(spec),):
                cases[(name, h, loop)] = prepare(spec, n_programs, steps, loop)
            cases[(name, h, "overhead")] = prepare(spec, n_programs, steps, False, with_apply=False)
    best = {k: float("inf") for k in cases}
    for _ in range(rounds):
        for k, (f, args, _) in cases.items():
            t = time.perf_counter()
            jax.block_until_ready(f(*args))
            best[k] = min(best[k], time.perf_counter() - t)
    rows, n = [], n_programs * steps
    for (name, h, loop), (_, _, compile_s) in cases.items():
        if loop == "overhead":
            continue
        net = max(best[(name, h, loop)] - best[(name, h, "overhead")], 1e-12)
        rows.append(
            {
                "set": name,
                "head": h,
                "evaluator": "loop" if loop else "unrolled",
                "compile_s": round(compile_s, 2),
                "ns_per_eval": round(net / n * 1e9, 1),
                "ns_per_head_position": round(net / n / h * 1e9, 2),
            }
        )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--programs", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--heads", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--both", action="store_true", help="time the unrolled and the loop evaluator at every head")
    ap.add_argument("--sets", nargs="+", choices=("GEP-NN", "moGEP"), default=None, help="default: both")
    args = ap.parse_args(argv)
    print(
        f"backend {jax.default_backend()}, {jax.device_count()} device(s); "
        f"{args.programs} programs x {args.steps} steps; loop evaluator from head {program.LOOP_HEAD}"
    )
    print(f"{'set':7s} {'head':>4s} {'evaluator':9s} {'compile s':>9s} {'ns/eval':>8s} {'ns/head pos':>11s}")
    for r in measure(args.heads, args.programs, args.steps, args.both, sets=args.sets):
        print(
            f"{r['set']:7s} {r['head']:4d} {r['evaluator']:9s} {r['compile_s']:9.2f} {r['ns_per_eval']:8.1f} "
            f"{r['ns_per_head_position']:11.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
