"""``gepjax demo``: evolve the exclusive-or with GEP-NN step units
(Ferreira's "Designing Neural Networks Using Gene Expression Programming",
Table 2, redundant system; see ``gepjax.problems.boolean.xor``) and print a solution.

Twenty independent runs of 30 individuals x 50 generations run as one
vmapped, compiled call (a ``vmap`` over ``gepjax.init`` / ``gepjax.run``); the
first run that reaches 4 hits is shown as its Karva string, its weight
array, the network it encodes, and its truth table."""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="gepjax demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args(argv)
    if not 0 <= args.seed <= 2**32 - 1 or args.runs < 1:  # as `gepjax demo` checks them
        ap.error(f"--seed must be in [0, {2**32 - 1}] and --runs >= 1, got {args.seed} and {args.runs}")

    from gepjax import karva, program
    from gepjax.experiments import status
    from gepjax.genome import Population
    from gepjax.problems import boolean
    from gepjax.task import succeeded

    problem = boolean.xor()
    spec = problem.spec
    print(
        f"XOR with GEP-NN: D/T/Q step neurons, h={spec.head}, chromosome length {spec.chromosome_len}, "
        f"threshold {spec.fixed_threshold:g}, {args.runs} runs x {problem.pop_size} individuals x "
        f"{problem.n_generations} generations (seed {args.seed})"
    )
    t = time.perf_counter()
    with status.waiting(
        f"compiling and running the {args.runs} runs ...", repeat="compiling and running ...", delay=1.0
    ):
        states, metrics = boolean.evolve_setup(problem, seed=args.seed, n_runs=args.runs)
        best = np.asarray(metrics.best_so_far)
    secs = time.perf_counter() - t
    ok = np.asarray(succeeded(problem.task, best[:, -1], float(problem.params.task.y.shape[0])))
    print(f"solved in {int(ok.sum())}/{args.runs} runs ({secs:.1f} s, compilation included)")
    if not ok.any():
        print("no run solved XOR with this seed; try --seed 1")
        return 1
    r = int(np.argmax(ok))
    gen = int(np.argmax(best[r] >= 4))
    ind = Population(states.best_genes[r], states.best_weights[r])
    print(f"\nrun {r}, first solved in generation {gen} (0 = the initial population):")
    print("  chromosome:", karva.to_karva(spec, ind)[0])
    print("  weights:   ", "{" + ", ".join(f"{w:.3f}" for w in np.asarray(ind.weights[0])) + "}")
    print("  network:   ", karva.to_expression(spec, ind, problem.params.eval)[0])
    prog = program.decode(spec, ind, problem.params.eval)
    X = problem.params.task.X
    out = np.asarray(jax.vmap(lambda x: program.apply(spec, prog, x))(X))[:, 0]
    print("  a b | out")
    for (a, b), o in zip(np.asarray(X).astype(int), out):
        print(f"  {a} {b} |  {o:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
