"""The robot's studies beyond the paper's tables, run by ``gepjax study``:

- ``gepjax study fidelity RESULTS_DIR [--out DIR]`` (:func:`fidelity_report`):
  the success of every setting of ``configs/fidelity.toml`` beside Table IV
  of the paper (GEP-NN ramp 50 % / 45 %, linear 20 % / 35 % in env1 / env2,
  of 20 runs each, :mod:`.paper`), with Wilson 95 % intervals and two-sided
  Fisher exact tests against the paper's counts, Holm-corrected across all
  of them (:mod:`gepjax.experiments.proportions`); default ``--out
  docs/results/fidelity`` (``fidelity.md``, ``fidelity.csv``).
- ``gepjax study generalisation RESULTS_DIR [--out DIR]``
  (:func:`generalisation_summary`): coverage of held-out rooms per training
  regime of ``configs/generalisation.toml``: a table, box plots of the
  coverage distributions and two-sided Mann-Whitney U tests between regimes
  on the runs' mean coverage (the run is the independent replicate),
  Holm-corrected.
- ``gepjax study bench`` (:func:`bench_train_on`): seconds per robot-step of
  a joint training set (``train_on = "all"``) against one room padded to the
  same shapes, and of noise against none; printed, not asserted.

The report parts that every sweep of the robot writes (robustness under
noise, generalisation to ``test_rooms``) are in :mod:`.reports`.
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
import time
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from gepjax.errors import UserError
from gepjax.experiments._text import csv_text, md_table

from . import task as _task
from .paper import PAPER_RUNS, PAPER_SUCCESSES
from .reports import GENERALISATION_HEAD, coverage_rows, folder, format_rows, test_room_names, write

# --- the fidelity study --------------------------------------------------------------


def _setting_of(label: str, specs) -> str:
    for s in specs:
        if label == s.label or label.startswith(s.label + "["):
            return s.label
    return label.split("[")[0]


def fidelity_rows(directory):
    """``(setting, activation, room, successes, runs, paper successes)`` of a
    fidelity results folder, in variant and room order; rows without a
    paper count (another activation or room) have ``None`` there."""
    results = folder(directory)
    cfg, variants, res = results.config, results.variants, results.result
    rows = []
    for vi, label in enumerate(res.variants):
        c = variants[label]
        act = c.activation if c.neural else c.function_set
        for ri, room in enumerate(res.rooms):
            rows.append(
                (
                    _setting_of(label, cfg.variants),
                    act,
                    room,
                    int(res.success[vi, ri].sum()),
                    res.n_runs,
                    PAPER_SUCCESSES.get((act, room)),
                )
            )
    return rows, cfg, variants, res


def _setting_text(cfg) -> str:
    hz = "every step" if cfg.sensor_hz == "every_step" else f"{cfg.sensor_hz:g} Hz ({cfg.sensor_schedule})"
    noise = []
    if cfg.sensor_noise > 0:
        noise.append(f"sensor noise {cfg.sensor_noise:g} m")
    if cfg.motor_noise > 0:
        noise.append(f"motor noise {cfg.motor_noise:g}")
    return f"sensing {hz}, collision {cfg.collision}" + (", " + ", ".join(noise) if noise else "")


def _noise_fractions(d: pathlib.Path, cfg, variants) -> dict:
    """(setting, activation, room) -> the runs' fractions of noise trials at
    the maximum, from the folder's ``robustness.csv`` (empty without it)."""
    robust: dict = {}
    if (d / "robustness.csv").exists():
        with open(d / "robustness.csv", newline="", encoding="utf-8") as fh:
            for rec in csv.DictReader(fh):
                key = (_setting_of(rec["variant"], cfg.variants), variants[rec["variant"]].activation, rec["room"])
                robust.setdefault(key, []).append(float(rec["fraction_at_maximum"]))
    return robust


def _fidelity_rows_out(rows, by_label, robust):
    """The Markdown and CSV rows of the fidelity table."""
    from gepjax.experiments import proportions

    table, csv_rows = [], []
    for s, a, room, k, n, pk in rows:
        lo, hi = proportions.wilson(k, n)
        c = by_label.get(f"{s} {a} {room}")
        paper = "" if pk is None else f"{pk}/{PAPER_RUNS} ({100 * pk / PAPER_RUNS:.0f} %)"
        r = robust.get((s, a, room))
        table.append(
            (
                s,
                a,
                room,
                f"{k}/{n} ({100 * k / n:.0f} %)",
                f"{100 * lo:.0f}-{100 * hi:.0f} %",
                paper,
                "" if c is None else proportions.format_p(c.p),
                "" if c is None else proportions.format_p(c.p_holm),
                "" if r is None else f"{100 * np.mean(r):.0f} %",
            )
        )
        csv_rows.append(
            (
                s,
                a,
                room,
                k,
                n,
                lo,
                hi,
                "" if pk is None else pk,
                PAPER_RUNS if pk is not None else "",
                "" if c is None else c.p,
                "" if c is None else c.p_holm,
                "" if r is None else float(np.mean(r)),
            )
        )
    return table, csv_rows


def fidelity_report(results_dir, out=None) -> list[pathlib.Path]:
    """The fidelity study's table (see the module docstring).

    Args:
        results_dir: the results folder of ``configs/fidelity.toml``.
        out: the folder for ``fidelity.md``/``fidelity.csv`` (default
            ``docs/results/fidelity``).

    Returns:
        The paths written.
    """
    from gepjax.experiments import proportions

    d = pathlib.Path(results_dir)
    out = pathlib.Path(out) if out is not None else pathlib.Path("docs/results/fidelity")
    rows, cfg, variants, res = fidelity_rows(d)
    tested = [r for r in rows if r[5] is not None]
    comps = proportions.compare([(f"{s} {a} {room}", k, n, pk, PAPER_RUNS) for s, a, room, k, n, pk in tested])
    by_label = {c.label: c for c in comps}
    robust = _noise_fractions(d, cfg, variants)
    table, csv_rows = _fidelity_rows_out(rows, by_label, robust)
    settings = []
    for spec in cfg.variants:
        first = next(v for label, v in variants.items() if _setting_of(label, cfg.variants) == spec.label)
        settings.append(f"- **{spec.label}**: {_setting_text(first)}")
    meta = res.meta
    lines = [
        "# Simulator fidelity: success against Table IV of the paper",
        "",
        f"{res.n_runs} runs of {res.n_generations} generations per setting, activation and room "
        f"(config `{cfg.name}`, results `{d.name}`"
        + (f", {meta['wall_time_s']} s on {meta.get('device', '?')}" if "wall_time_s" in meta else "")
        + ").",
        "",
        "Settings:",
        "",
        *settings,
        "",
        "Success: a run whose best covers every wall-adjacent cell without a penalty (Table I's maximum). "
        "Interval: Wilson 95 %. p: two-sided Fisher exact test of our successes and failures against the "
        f"paper's ({PAPER_RUNS} runs each: ramp 10 and 9, linear 4 and 7 in env1 and env2); "
        f"Holm: adjusted across all {len(comps)} comparisons of the table. A small p says the setting's rate "
        "differs from the paper's; a large one says the runs cannot tell them apart, not that they agree.",
        "",
        md_table(
            [
                "setting",
                "activation",
                "room",
                "ours",
                "95 % interval",
                "paper (Table IV)",
                "Fisher p",
                "Holm p",
                "noise trials at max",
            ],
            table,
            "---|---|---|" + "---:|" * 6,
        ),
    ]
    if robust:
        lines += [
            "",
            "Noise trials at max: the mean over runs of the fraction of 100 fresh noise trials in which the "
            "run's final best reaches the maximum (robustness.md in the results folder).",
        ]
    return [
        write(out / "fidelity.md", "\n".join(lines) + "\n"),
        write(
            out / "fidelity.csv",
            csv_text(
                (
                    "setting",
                    "activation",
                    "room",
                    "successes",
                    "runs",
                    "wilson_low",
                    "wilson_high",
                    "paper_successes",
                    "paper_runs",
                    "fisher_p",
                    "holm_p",
                    "noise_fraction_at_maximum",
                ),
                csv_rows,
            ),
        ),
    ]


# --- the generalisation study --------------------------------------------------------


def _mann_whitney(a, b) -> float:
    from scipy.stats import mannwhitneyu

    if len(a) == 0 or len(b) == 0 or (np.ptp(np.concatenate([a, b])) == 0):
        return float("nan") if len(a) == 0 or len(b) == 0 else 1.0
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _coverage_figure(cov, regimes, sets, name, out: pathlib.Path) -> pathlib.Path:
    """``generalisation_coverage.png``: box plots of the coverage of every
    evaluation, one panel per test set, one box per training regime."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1.5 + 0.9 * len(regimes) * len(sets), 4.0), layout="constrained")
    axes = fig.subplots(1, len(sets), squeeze=False, sharey=True)[0]
    for ax, g in zip(axes, sets):
        data = [cov.get((reg, g), []) for reg in regimes]
        ax.boxplot([x if x else [np.nan] for x in data], showmeans=True)
        ax.set_xticks(range(1, len(regimes) + 1), [name[r] for r in regimes], rotation=20, ha="right", fontsize=8)
        ax.set_title(f"test: {g}", fontsize=9)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("coverage (wall-adjacent cells visited / count)")
    fig.suptitle("Coverage of the test rooms per training regime (every run, room and start)", fontsize=10)
    png = out / "generalisation_coverage.png"
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    return png


def generalisation_summary(results_dir, out=None) -> list[pathlib.Path]:
    """The generalisation study's summary of a results folder whose report
    wrote ``generalisation.csv``: per training regime (variant and training
    rooms) and test set, the coverage table; ``generalisation_coverage.png``
    (box plots of the coverage of every evaluation, one panel per test set);
    and two-sided Mann-Whitney U tests between every pair of regimes on the
    runs' mean coverage of each test set, Holm-corrected across all of them.

    Args:
        results_dir: the results folder.
        out: where to write ``generalisation_summary.md`` and the PNG
            (default: the results folder).

    Returns:
        The paths written.
    """

    from gepjax.experiments.stats import format_p, holm

    d = pathlib.Path(results_dir)
    out = pathlib.Path(out) if out is not None else d
    src = d / "generalisation.csv"
    if not src.exists():
        raise UserError(str(src), "missing: set test_rooms in the config and run the report (gepjax report DIR)")
    results = folder(d)
    cfg, variants = results.config, results.variants
    groups = {}
    for c in variants.values():
        groups.update(dict(test_room_names(c.test_rooms)))
    with open(src, newline="", encoding="utf-8") as fh:
        records = list(csv.DictReader(fh))
    regimes, sets = [], []
    for rec in records:
        reg = (rec["variant"], rec["train_rooms"])
        if reg not in regimes:
            regimes.append(reg)
        g = groups.get(rec["test_room"], rec["test_room"])
        if g not in sets:
            sets.append(g)
    cov: dict[tuple, list] = {}
    per_run: dict[tuple, dict] = {}
    for rec in records:
        reg, g = (rec["variant"], rec["train_rooms"]), groups.get(rec["test_room"], rec["test_room"])
        c = int(rec["covered"]) / int(rec["wall_adjacent"])
        cov.setdefault((reg, g), []).append(c)
        per_run.setdefault((reg, g), {}).setdefault(rec["run"], []).append(c)
    name = {reg: (reg[1] if len({v for v, _ in regimes}) == 1 else f"{reg[0]} / {reg[1]}") for reg in regimes}
    tests = []
    for g in sets:
        for i, a in enumerate(regimes):
            for b in regimes[i + 1 :]:
                xa = np.array([np.mean(v) for v in per_run.get((a, g), {}).values()])
                xb = np.array([np.mean(v) for v in per_run.get((b, g), {}).values()])
                tests.append(
                    (
                        g,
                        a,
                        b,
                        len(xa),
                        len(xb),
                        float(np.median(xa)) if len(xa) else float("nan"),
                        float(np.median(xb)) if len(xb) else float("nan"),
                        _mann_whitney(xa, xb),
                    )
                )
    adjusted = holm([t[-1] for t in tests]) if tests else []
    png = _coverage_figure(cov, regimes, sets, name, out)
    rows = coverage_rows(records, groups)
    lines = [
        "# Generalisation: coverage of held-out rooms per training regime",
        "",
        f"Config `{cfg.name}`: every run's best controller of each training regime, evaluated in the test rooms "
        "from the map's start and from random starts (generalisation.csv). Coverage: wall-adjacent cells "
        "visited over the room's count.",
        "",
        md_table(GENERALISATION_HEAD, format_rows(rows), "---|---|---|---|" + "---:|" * 6),
        "",
        f"![coverage distributions]({os.path.relpath(png, out)})",
        "",
        "## Tests",
        "",
        "Two-sided Mann-Whitney U tests between training regimes on each run's mean coverage of a test set "
        "(map and random starts together): the regimes' runs are independent replicates; Holm-adjusted "
        f"across all {len(tests)} tests.",
        "",
        md_table(
            ["test set", "regime A", "regime B", "runs A", "runs B", "median A", "median B", "p", "Holm p"],
            [
                (g, name[a], name[b], na, nb, f"{ma:.3f}", f"{mb:.3f}", format_p(p), format_p(float(ph)))
                for (g, a, b, na, nb, ma, mb, p), ph in zip(tests, adjusted)
            ],
            "---|---|---|" + "---:|" * 6,
        ),
    ]
    return [write(out / "generalisation_summary.md", "\n".join(lines) + "\n"), png]


# --- the cost of joint training and of noise -------------------------------------------


def bench_train_on(
    rooms: Sequence[str] = ("env1", "env2"),
    population: int = 100,
    runs: int = 4,
    seconds: float = 50.0,
    repeat: int = 5,
) -> dict:
    """Seconds per robot-step of one fitness evaluation of ``runs`` x
    ``population`` individuals: a joint set of ``rooms`` (``train_on =
    "all"``) against the first room alone padded to the same shapes (as a
    joint set of one, ``single``, and as a plain room, ``plain``), and the
    single room with sensor noise (0.01 m, one trial) against none.

    Returns:
        ``{"joint", "single", "plain", "noisy", ...}``: seconds per
        robot-step, and their ratios ``joint_over_single``,
        ``joint_over_plain``, ``noise_over_none``.
    """
    from gepjax import evolve
    from gepjax.experiments import build
    from gepjax.experiments.config import load_config

    base = {"rooms": list(rooms), "population": population, "seconds": seconds}
    cfg_all = load_config({**base, "train_on": "all"})
    cfg_noise = load_config({**base, "train_on": "all", "sensor_noise": 0.01})
    inst = build.instances(cfg_all)[0]
    n_rooms = len(_task.room_entries(cfg_all)[0].rooms)
    single_tp = inst.params._replace(room=jax.tree.map(lambda a: a[:1], inst.params.room), room_valid=np.ones(1, bool))
    spec = cfg_all.spec()
    keys = jax.vmap(lambda k: evolve.run_key(0, k))(jnp.arange(runs))
    pops = jax.vmap(lambda k: evolve._init(k, spec, population).population)(keys)
    steps = _task.n_steps(cfg_all)

    def compiled(cfg, tp):
        task = build.build_task(cfg)
        ep = build.evolve_params(cfg, tp)
        fn = jax.jit(jax.vmap(lambda p, k: evolve.evaluate_fitness(spec, task, p, ep, k)))
        jax.block_until_ready(fn(pops, keys))
        return fn

    plain_cfg = load_config({**base, "rooms": [rooms[0]]})
    plain_tp = inst.params._replace(room=jax.tree.map(lambda a: a[0], inst.params.room), room_valid=None)
    fns = {
        "joint": compiled(cfg_all, inst.params),
        "single": compiled(cfg_all, single_tp),
        "plain": compiled(plain_cfg, plain_tp),
        "noisy": compiled(cfg_noise, single_tp._replace(sim=_task.sim_params_of(cfg_noise))),
    }
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeat):  # interleaved, the best of each: other load on the machine hits all alike
        for name, fn in fns.items():
            t = time.perf_counter()
            jax.block_until_ready(fn(pops, keys))
            best[name] = min(best[name], time.perf_counter() - t)
    per = runs * population * steps
    t_joint, t_single, t_plain, t_noisy = (
        best["joint"] / (per * n_rooms),
        best["single"] / per,
        best["plain"] / per,
        best["noisy"] / per,
    )
    return {
        "joint": t_joint,
        "single": t_single,
        "plain": t_plain,
        "noisy": t_noisy,
        "rooms": n_rooms,
        "joint_over_single": t_joint / t_single,
        "joint_over_plain": t_joint / t_plain,
        "noise_over_none": t_noisy / t_single,
        "device": jax.devices()[0].device_kind,
        "robots": runs * population,
    }


# --- command line: gepjax study ---------------------------------------------------------


def _print_paths(paths) -> int:
    for path in paths:
        print(path)
    return 0


def _cmd_fidelity(args) -> int:
    return _print_paths(fidelity_report(args.results_dir, args.out))


def _cmd_generalisation(args) -> int:
    return _print_paths(generalisation_summary(args.results_dir, args.out))


def _cmd_bench(args) -> int:
    r = bench_train_on(args.rooms, args.population, args.runs, args.seconds)
    print(
        f"{r['device']}, {r['robots']} robots: joint set of {r['rooms']} rooms "
        f"{1e9 * r['joint']:.1f} ns/robot-step, one room padded alike {1e9 * r['single']:.1f} ns "
        f"(x{r['joint_over_single']:.2f}; as a plain room {1e9 * r['plain']:.1f} ns, x{r['joint_over_plain']:.2f}); "
        f"sensor noise {1e9 * r['noisy']:.1f} ns (x{r['noise_over_none']:.2f})"
    )
    print(json.dumps(r))
    return 0


def add_cli(subparsers) -> None:
    """Add the studies to ``gepjax study`` (the generic command loads this
    module only when a study runs)."""
    f = subparsers.add_parser("fidelity", help="success of each fidelity setting against Table IV")
    f.add_argument("results_dir")
    f.add_argument("--out", default="docs/results/fidelity")
    f.set_defaults(fn=_cmd_fidelity)
    g = subparsers.add_parser("generalisation", help="coverage of held-out rooms per training regime")
    g.add_argument("results_dir")
    g.add_argument("--out", default=None, help="default: the results folder")
    g.set_defaults(fn=_cmd_generalisation)
    b = subparsers.add_parser("bench", help="cost per robot-step of train_on='all' and of noise")
    b.add_argument("--rooms", nargs="+", default=["env1", "env2"])
    b.add_argument("--population", type=int, default=100)
    b.add_argument("--runs", type=int, default=4)
    b.add_argument("--seconds", type=float, default=50.0)
    b.set_defaults(fn=_cmd_bench)


__all__ = ["add_cli", "bench_train_on", "fidelity_report", "fidelity_rows", "generalisation_summary"]
