"""gepjax's GEP against geppy's (on DEAP): the same algorithm, the same
settings on both sides, on regression problems where runs fail often enough
for a difference in success rate to show.

Both sides: ``+ - * /`` (division protected: 1 where ``|b| < 1e-6``), one
terminal ``x``, 3 genes of head 6 linked by ``+``, fitness ``1000 / (1 +
MSE)`` (non-finite: 0), success when the MSE falls below 1e-4, roulette
selection on raw fitness with one elite, random heads half functions, the
operator rates below, IS lengths ``1 .. h-1`` and RIS lengths ``2 .. h``
(geppy's own ranges).  geppy runs its ``gep_simple`` with its documented
operators; gepjax runs ``gepjax.init``/``gepjax.run`` vmapped over the runs
(the engine ``gepjax.sweep`` compiles; the quartic is also run through
``gepjax.sweep`` and must give the same histories).  gepjax's ``G``
generations evaluate populations ``0 .. G-1``; geppy's ``n_generations``
evaluates ``0 .. n``, so geppy gets ``G - 1``.  What cannot be matched is
listed in ``DIFFERENCES`` and written to the results.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import operator
import random

import numpy as np

from benchmarks.peers.common import Table, Timer, figure, first_success, fisher, success_curve, wilson

MSE_SUCCESS = 1e-4
MAX_FITNESS = 1000.0
SUCCESS_LEVEL = MAX_FITNESS / (1.0 + MSE_SUCCESS)

# Operator rates of both sides (configs/symreg.toml's, which are the paper's
# Table III, plus inversion 0.1 as in Ferreira's regression runs and geppy's
# docstring); mutation is 2 per chromosome (gepjax "2/L", geppy "2p").
RATES = dict(
    inversion=0.1,
    is_transposition=0.1,
    ris_transposition=0.1,
    gene_transposition=0.1,
    one_point=0.7,
    two_point=0.2,
    gene_recombination=0.1,
)
HEAD, GENES = 6, 3

DIFFERENCES = (
    "point mutation: gepjax draws the new symbol uniformly among the allowed symbols other than the current one "
    "(a head position becomes a function with odds 3/4 from a function, 1 from the terminal x); geppy draws a "
    "function or a terminal with odds 1/2 each and may redraw the same symbol (a no-op)",
    "IS transposition: geppy inserts at a site where the whole transposon fits in the head; gepjax at any head "
    "site but the root, truncating the head",
    "RIS transposition: geppy starts at a function chosen uniformly among the head's functions, of any gene, and "
    "may insert it into another gene; gepjax scans from a random head point to the first function, in the same gene",
    "inversion: geppy draws a length in 2..h then a start; gepjax two distinct head positions",
    "gene transposition and gene recombination: geppy swaps gene 0 with another (gepjax moves the gene to the front) "
    "and may swap genes at different positions of the two parents; with the linker + the gene order does not "
    "change the expression",
    "recombination cut points: geppy's one-point cut may fall after the last symbol (no exchange); gepjax's never",
    "elitism: geppy selects P-1 parents and varies them beside the elite; gepjax selects P, varies them and "
    "overwrites slot 0 with the elite",
    "arithmetic: gepjax evaluates in float32 and saturates nodes at 2^100; geppy in float64 NumPy (overflow "
    "gives inf, fitness 0)",
)


@dataclasses.dataclass(frozen=True)
class Problem:
    """A regression target on fixed samples, with the run size of both sides."""

    name: str
    what: str
    coeffs: tuple[float, ...]
    xs: str  # "grid": 20 points evenly in [-2, 2]; "nguyen": 20 points U(-1, 1), seed 0
    population: int
    generations: int

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        if self.xs == "grid":
            x = np.linspace(-2.0, 2.0, 20)
        else:
            x = np.sort(np.random.default_rng(0).uniform(-1.0, 1.0, 20))
        y = sum(c * x**k for k, c in enumerate(self.coeffs))
        return x, y


PROBLEMS = (
    Problem("quartic", "x^4+x^3+x^2+x (Ferreira), 20 points in [-2, 2]", (0, 1, 1, 1, 1), "grid", 30, 20),
    Problem("nguyen3", "Nguyen-3: x^5+x^4+x^3+x^2+x, 20 points U(-1, 1)", (0, 1, 1, 1, 1, 1), "nguyen", 50, 100),
    Problem("nguyen1", "Nguyen-1: x^3+x^2+x, 20 points U(-1, 1)", (0, 1, 1, 1), "nguyen", 20, 20),
)


# --------------------------------------------------------------------------- gepjax


def _gepjax_setup(p: Problem):
    import jax.numpy as jnp

    from gepjax import GenomeSpec, TransposonLengths, eval_params, function_set, transform_id
    from gepjax.evolve import EvolveParams
    from gepjax.operators import make_rates
    from gepjax.problems.regression import RegressionData, regression_task

    spec = GenomeSpec(
        head=HEAD, n_genes=GENES, functions=function_set("arithmetic"), terminals=("x",), combine="link", linker="+"
    )
    rates = make_rates(mutation=2.0 / spec.chromosome_len, weight_mutation=0.0, dw_transposition=0.0, **RATES)
    x, y = p.data()
    data = RegressionData(jnp.asarray(x[:, None], jnp.float32), jnp.asarray(y, jnp.float32))
    params = EvolveParams(eval_params("linear"), rates, transform_id("clamp_zero"), data)
    lengths = TransposonLengths(is_lengths=tuple(range(1, HEAD)), ris_lengths=tuple(range(2, HEAD + 1)))
    return spec, regression_task(spec, "peers-regression"), params, lengths


def gepjax_runs(p: Problem, runs: range, seed: int = 0):
    """``(runs, G)`` best-so-far fitness of gepjax runs ``runs`` (keys
    ``run_key(seed, r)``), one jitted program per call (compiled here), and
    a zero-argument call of that compiled program (to time it warm)."""
    import jax

    import gepjax

    spec, task, params, lengths = _gepjax_setup(p)

    def one(key):
        state = gepjax.init(key, spec, p.population)
        return gepjax.run(state, spec, task, params, p.generations, 1, lengths)[1].best_so_far

    keys = gepjax.evolve.run_keys(seed, jax.numpy.asarray(list(runs)))
    f = jax.jit(jax.vmap(one))
    return np.asarray(f(keys), np.float64), lambda: jax.block_until_ready(f(keys))


def gepjax_sweep_quartic(p: Problem, runs: int, seed: int = 0) -> np.ndarray:
    """The quartic through ``gepjax.sweep`` (task ``symreg``, the same
    settings): ``(runs, G)`` best fitness per generation."""
    import gepjax

    cfg = dict(
        name="peers-quartic",
        task="symreg",
        function_set="arithmetic",
        terminals=["x"],
        head=HEAD,
        genes=GENES,
        combine="link",
        linker="+",
        population=p.population,
        generations=p.generations,
        runs=runs,
        seed=seed,
        chunk=p.generations,
        mutation="2/L",
        weight_mutation=0.0,
        dw_transposition=0.0,
        is_lengths=list(range(1, HEAD)),
        ris_lengths=list(range(2, HEAD + 1)),
        **RATES,
    )
    return np.asarray(gepjax.sweep(cfg, progress=False).best_fitness[0, 0], np.float64)


# --------------------------------------------------------------------------- geppy


def _protected_div(a, b):
    with np.errstate(all="ignore"):
        small = np.abs(b) < 1e-6
        return np.where(small, 1.0, a / np.where(small, 1.0, b))


def _link_add(*xs):
    return sum(xs)


def _geppy():
    with contextlib.redirect_stdout(io.StringIO()):  # geppy prints a notice when graphviz is absent
        import geppy
    return geppy


def geppy_toolbox(p: Problem):
    """geppy's toolbox for ``p``, as its documented examples build it, with
    the shared settings (module docstring)."""
    gep = _geppy()
    from deap import base, creator, tools

    if not hasattr(creator, "PeersFitnessMax"):
        creator.create("PeersFitnessMax", base.Fitness, weights=(1.0,))
        creator.create("PeersIndividual", gep.Chromosome, fitness=creator.PeersFitnessMax)
    pset = gep.PrimitiveSet("Main", input_names=["x"])
    pset.add_function(operator.add, 2)
    pset.add_function(operator.sub, 2)
    pset.add_function(operator.mul, 2)
    pset.add_function(_protected_div, 2, name="protected_div")
    x, y = p.data()
    tb = gep.Toolbox()
    tb.register("gene_gen", gep.Gene, pset=pset, head_length=HEAD)
    tb.register("individual", creator.PeersIndividual, gene_gen=tb.gene_gen, n_genes=GENES, linker=_link_add)
    tb.register("population", tools.initRepeat, list, tb.individual)
    tb.register("compile", gep.compile_, pset=pset)

    def evaluate(ind):
        with np.errstate(all="ignore"):
            pred = np.broadcast_to(tb.compile(ind)(x), x.shape)
            mse = float(np.mean((pred - y) ** 2))
        f = MAX_FITNESS / (1.0 + mse)
        return (f if np.isfinite(f) else 0.0,)

    tb.register("evaluate", evaluate)
    tb.register("select", tools.selRoulette)
    tb.register("mut_uniform", gep.mutate_uniform, pset=pset, ind_pb="2p", pb=1)
    tb.register("mut_invert", gep.invert, pb=RATES["inversion"])
    tb.register("mut_is_transpose", gep.is_transpose, pb=RATES["is_transposition"])
    tb.register("mut_ris_transpose", gep.ris_transpose, pb=RATES["ris_transposition"])
    tb.register("mut_gene_transpose", gep.gene_transpose, pb=RATES["gene_transposition"])
    tb.register("cx_1p", gep.crossover_one_point, pb=RATES["one_point"])
    tb.register("cx_2p", gep.crossover_two_point, pb=RATES["two_point"])
    tb.register("cx_gene", gep.crossover_gene, pb=RATES["gene_recombination"])
    return tb


def geppy_run(p: Problem, tb, run: int, seed: int = 0) -> np.ndarray:
    """``(G,)`` best fitness per generation of geppy run ``run``
    (``random.seed(seed * 100003 + run)``)."""
    gep = _geppy()
    from deap import tools

    random.seed(seed * 100003 + run)
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("max", np.max)
    pop = tb.population(n=p.population)
    _, log = gep.gep_simple(pop, tb, n_generations=p.generations - 1, n_elites=1, stats=stats, verbose=False)
    return np.maximum.accumulate(np.asarray(log.select("max"), np.float64))


# --------------------------------------------------------------------------- the comparison


@dataclasses.dataclass
class Sizes:
    runs: int = 100  # runs per side for the success rates
    problems: tuple[str, ...] = ("quartic", "nguyen1", "nguyen3")
    population: int | None = None  # override (quick)
    generations: int | None = None
    sweep_check: bool = True  # also run the quartic through gepjax.sweep and compare the histories


def _sized(p: Problem, s: Sizes) -> Problem:
    return dataclasses.replace(p, population=s.population or p.population, generations=s.generations or p.generations)


def compare(out, sizes: Sizes, log=print) -> dict:
    """Run the comparison; write ``geppy.csv``/``.md``/``.png`` and
    ``geppy-speed.csv``/``.md`` under ``out``; return the summary."""
    problems = [_sized(p, sizes) for p in PROBLEMS if p.name in sizes.problems]
    import gepjax  # noqa: F401  (imports are outside every timing, on both sides)

    _geppy()
    rows, speed_rows, panels, summary = [], [], [], {"problems": {}, "differences": list(DIFFERENCES)}
    for p in problems:
        n = sizes.runs
        # Interleaved speeds: one run each side (gepjax compiles its one-run program), then the
        # success runs (gepjax: n runs in one program, compiled; geppy: every run timed), then
        # gepjax again on the warm program for the per-run time after compile.
        with Timer() as t_j1:
            gepjax_runs(p, range(1), seed=1)
        tb = geppy_toolbox(p)
        with Timer() as t_p1:
            geppy_run(p, geppy_toolbox(p), 10**6)
        with Timer() as t_jn:
            bj, again = gepjax_runs(p, range(n))
        per_run_p = []
        bp = []
        for r in range(n):
            with Timer() as t:
                bp.append(geppy_run(p, tb, r))
            per_run_p.append(t.seconds)
        bp = np.stack(bp)
        warm = []
        for _ in range(3):
            with Timer() as t:
                again()
            warm.append(t.seconds)
        fj, fp = first_success(bj, SUCCESS_LEVEL), first_success(bp, SUCCESS_LEVEL)
        kj, kp = int((fj >= 0).sum()), int((fp >= 0).sum())
        pval = fisher(kj, n, kp, n)
        check = None
        if p.name == "quartic" and sizes.sweep_check:
            sw = gepjax_sweep_quartic(p, n)
            check = bool(np.array_equal(np.maximum.accumulate(sw, axis=1), bj))
        for side, k, f, b in (("gepjax", kj, fj, bj), ("geppy", kp, fp, bp)):
            lo, hi = wilson(k, n)
            med = float(np.median(f[f >= 0])) if (f >= 0).any() else float("nan")
            rows.append(
                [p.name, side, p.population, p.generations, n, k, k / n, lo, hi, pval, med, float(np.median(b[:, -1]))]
            )
        geppy_100 = float(np.sum(per_run_p)) * 100.0 / n
        speed_rows += [
            [
                p.name,
                "per run after compile (s)",
                min(warm) / n,
                float(np.median(per_run_p)),
                float(np.median(per_run_p)) / (min(warm) / n),
            ],
            [
                p.name,
                "100 runs end to end (s)",
                t_jn.seconds * 100.0 / n,
                geppy_100,
                geppy_100 / (t_jn.seconds * 100 / n),
            ],
            [p.name, "one run end to end (s)", t_j1.seconds, t_p1.seconds, t_p1.seconds / t_j1.seconds],
        ]
        gens = np.arange(p.generations)
        panels.append(
            (
                f"{p.name} (P={p.population}, G={p.generations}, {n} runs)",
                "generation",
                {
                    f"gepjax {kj}/{n}": (gens, success_curve(fj, p.generations)),
                    f"geppy {kp}/{n}": (gens, success_curve(fp, p.generations)),
                },
            )
        )
        summary["problems"][p.name] = dict(
            what=p.what,
            population=p.population,
            generations=p.generations,
            runs=n,
            gepjax_success=kj,
            geppy_success=kp,
            fisher_p=pval,
            quartic_sweep_identical=check,
        )
        log(
            f"geppy/{p.name}: gepjax {kj}/{n}, geppy {kp}/{n}, p={pval:.3g}; "
            f"per run {min(warm) / n:.2e} s vs {np.median(per_run_p):.2e} s"
        )
    header = [
        "problem",
        "side",
        "population",
        "generations",
        "runs",
        "successes",
        "rate",
        "wilson_lo",
        "wilson_hi",
        "fisher_p",
        "median_first_success_gen",
        "median_final_best",
    ]
    Table(header, rows).write(out, "geppy", "GEP: gepjax against geppy (success)")
    Table(["problem", "speed", "gepjax", "geppy", "geppy / gepjax"], speed_rows).write(
        out, "geppy-speed", "GEP: gepjax against geppy (seconds, same process, interleaved)"
    )
    figure(out / "geppy.png", panels)
    summary["table"] = {"header": header, "rows": rows}
    summary["speed"] = speed_rows
    return summary
