"""Reports of a results folder: Table IV, Figures 5-7 and Figure 8 of the
paper (section V), as Markdown, CSV and PNG (issue 4 item 4).

``report(dir)`` reads what :meth:`gepjax.experiments.results.SweepResult.save` wrote and
adds:

- ``success.md`` / ``success.csv``: the success-rate table (Table IV).
- ``fitness_best.png`` / ``fitness_mean.png``: best and mean population
  fitness over generations, one panel per room, one line per variant, the
  line the mean over runs and the band its standard deviation (``band="std"``,
  the paper's "average ... over the simulation runs") or the median and
  inter-quartile range (``band="iqr"``); the room's maximum dashed.
- ``stats.md`` / ``stats.json``: Friedman's test with (room, run) blocks and
  variants as treatments on the final best fitness and on the mean fitness
  (Figure 8's two panels; :data:`gepjax.experiments.stats.MEASURES`), average ranks,
  Nemenyi's CD, pairwise Wilcoxon signed-rank tests with Holm's correction.
- ``cd_best.png`` / ``cd_mean.png``: critical-difference diagrams (Figure 8:
  a bold bar joins variants that are not significantly different).
- ``report.md``: an index of all of it.

Figures use matplotlib's object API (``matplotlib.figure.Figure``) and never
pyplot, so no backend or display is needed and no global state changes.

Hooks: ``report(dir)`` also asks the results' problem (the config's
registered ``task``) for its ``figures`` hook (the robot: the best
controller's trajectory in each room) and lists what it writes in
``report.md``; ``report(dir, extra=[fn, ...])`` calls every ``fn(result,
directory) -> iterable of paths`` instead.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from gepjax.experiments import stats
from gepjax.experiments.results import SweepResult

ExtraHook = Callable[[SweepResult, Path], Iterable[os.PathLike | str]]


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20" if n <= 20 else "viridis"]
    return [cmap(i if n <= 20 else i / max(1, n - 1)) for i in range(n)]


def plot_curves(result: SweepResult, which: str, path: str | os.PathLike, *, band: str = "std") -> Path:
    """Fitness over generations (Figures 5-7): one panel per room, one line
    per variant with a band across runs.  ``which``: ``"best"`` (best of
    generation) or ``"mean"`` (mean population fitness).  A y-axis spanning
    large penalties (mean fitness with -1000 per wandering step) turns
    symmetric-logarithmic, linear within the room's maximum."""
    if which not in ("best", "mean"):
        raise ValueError(f"which must be 'best' or 'mean', got {which!r}")
    if band not in ("std", "iqr"):
        raise ValueError(f"band must be 'std' or 'iqr', got {band!r}")
    data = result.best_fitness if which == "best" else result.mean_fitness  # (V, R, runs, G)
    V, R, N, G = data.shape
    gens = np.arange(G)
    fig = Figure(figsize=(5.0 * R + 1.0, 3.8), layout="constrained")
    axes = fig.subplots(1, R, squeeze=False, sharey=False)[0]
    colors = _colors(V)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN generations plot as gaps
        for r, ax in enumerate(axes):
            for v in range(V):
                x = data[v, r]  # (runs, G)
                if band == "std":
                    mid = np.nanmean(x, axis=0)
                    sd = np.nanstd(x, axis=0, ddof=1) if N > 1 else np.zeros(G)
                    lo, hi = mid - sd, mid + sd
                else:
                    lo, mid, hi = np.nanpercentile(x, [25, 50, 75], axis=0)
                ax.plot(gens, mid, color=colors[v], lw=1.5, label=result.variants[v])
                if N > 1:
                    ax.fill_between(gens, lo, hi, color=colors[v], alpha=0.18, lw=0)
            top = result.max_fitness[r]
            ax.axhline(top, color="0.3", ls="--", lw=0.8)
            finite = data[:, r][np.isfinite(data[:, r])]
            if finite.size and finite.min() < -10.0 * max(1.0, abs(top)):
                # Linear up to the decade above the maximum, so that the
                # success region stays readable and decade ticks stay clean.
                ax.set_yscale("symlog", linthresh=10.0 ** math.ceil(math.log10(max(1.0, abs(top)))))
            ax.set_title(f"{result.rooms[r]} (max {top:g})")
            ax.set_xlabel("generation")
            ax.set_ylabel(f"{which} fitness")
            ax.grid(alpha=0.3)
    stat = "mean ± std" if band == "std" else "median, IQR"
    fig.suptitle(f"{'Best' if which == 'best' else 'Mean'} fitness over {N} runs ({stat})")
    axes[-1].legend(fontsize="small", loc="best")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def plot_cd(comparison: stats.Comparison, path: str | os.PathLike) -> Path:
    """A critical-difference diagram (Demšar 2006, Figure 8 of the paper):
    average ranks on an axis (1 = best, at the left), each variant's name
    joined to its rank, and a bold bar under every group of variants whose
    ranks lie within Nemenyi's CD (not significantly different)."""
    labels, ranks = comparison.labels, np.asarray(comparison.average_ranks, float)
    k = len(labels)
    order = np.argsort(ranks, kind="stable")
    left, right = order[: (k + 1) // 2], order[(k + 1) // 2:][::-1]
    n_rows = max(len(left), len(right))
    y_axis, step = 0.0, 0.5
    y0 = -0.45 - 0.3 * len(comparison.groups)  # first label row, under the group bars
    bottom = y0 - step * (n_rows - 1) - 0.35
    fig = Figure(figsize=(7.0, 0.55 * (1.15 - bottom)))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    lo_x, hi_x = 1.0, float(max(k, 2))
    ax.set_xlim(lo_x - 0.25 * (hi_x - lo_x) - 0.8, hi_x + 0.25 * (hi_x - lo_x) + 0.8)
    ax.set_ylim(bottom, 1.15)
    ax.plot([lo_x, hi_x], [y_axis, y_axis], color="k", lw=1)
    for t in range(1, int(hi_x) + 1):
        ax.plot([t, t], [y_axis, y_axis + 0.1], color="k", lw=1)
        ax.text(t, y_axis + 0.18, str(t), ha="center", va="bottom", fontsize=9)
    if comparison.cd is not None:
        cd = comparison.cd
        ax.plot([lo_x, lo_x + cd], [0.75, 0.75], color="k", lw=1.5)
        for x in (lo_x, lo_x + cd):
            ax.plot([x, x], [0.68, 0.82], color="k", lw=1)
        ax.text(lo_x + cd / 2, 0.85, f"CD = {cd:.2f}", ha="center", va="bottom", fontsize=9)
    # Group bars sit just under the axis, staggered.
    for g, members in enumerate(comparison.groups):
        rs = [ranks[labels.index(m)] for m in members]
        y = -0.25 - 0.3 * g
        ax.plot([min(rs) - 0.03, max(rs) + 0.03], [y, y], color="k", lw=4, solid_capstyle="butt")
    for side, idx in (("left", left), ("right", right)):
        for row, i in enumerate(idx):
            y = y0 - step * row
            x_end = lo_x - 0.15 if side == "left" else hi_x + 0.15
            ax.plot([ranks[i], ranks[i], x_end], [y_axis, y, y], color="0.25", lw=0.9)
            ax.text(x_end + (-0.08 if side == "left" else 0.08), y, f"{labels[i]} ({ranks[i]:.2f})",
                    ha="right" if side == "left" else "left", va="center", fontsize=9)
    ax.set_axis_off()
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def write_stats(result: SweepResult, directory: str | os.PathLike, *, alpha: float = 0.05) -> tuple[dict[str, stats.Comparison], list[Path]]:
    """``stats.md``, ``stats.json`` and the CD diagrams of Figure 8."""
    d = Path(directory)
    comps = stats.compare_result(result, alpha=alpha)
    written = []
    lines = ["# Statistical comparison (Friedman's test, Figure 8)", "",
             "Blocks: every (room, run) pair (run r of every variant shares one random stream, so runs are paired); "
             "treatments: the variants; rank 1 = highest fitness, ties share the average rank. "
             "Post-hoc: Nemenyi's critical difference, and Wilcoxon signed-rank tests with Holm's correction.", ""]
    for m, c in comps.items():
        lines.append(c.to_markdown())
        if c.cd is not None:
            written.append(plot_cd(c, d / f"cd_{m}.png"))
            lines += [f"![critical difference, {m}](cd_{m}.png)", ""]
    (d / "stats.md").write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    payload = {"alpha": alpha, "measures": stats.MEASURES, "comparisons": {m: c.to_dict() for m, c in comps.items()}}
    (d / "stats.json").write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return comps, [d / "stats.md", d / "stats.json", *written]


def report(results_dir: str | os.PathLike, *, extra: Sequence[ExtraHook] | None = None, alpha: float = 0.05,
           band: str = "std") -> list[Path]:
    """Write the report files of a results folder (see the module docstring)
    and return their paths.  ``extra``: hooks ``fn(result, directory) ->
    paths`` run after the standard files."""
    d = Path(results_dir)
    result = SweepResult.load(d)
    written: list[Path] = []
    for fmt in ("md", "csv"):
        p = d / f"success.{fmt}"
        p.write_text(result.success_table(fmt), encoding="utf-8")
        written.append(p)
    figures = [plot_curves(result, w, d / f"fitness_{w}.png", band=band) for w in ("best", "mean")]
    written += figures
    comps, stat_files = write_stats(result, d, alpha=alpha)
    written += stat_files
    extra_files: list[Path] = []
    if extra is None:
        extra = [problem_figures]
    for hook in extra:
        extra_files += [Path(p) for p in hook(result, d) or ()]
    written += extra_files
    index = d / "report.md"
    index.write_text(_index(result, comps, extra_files, d), encoding="utf-8")
    written.append(index)
    return written


def problem_figures(result: SweepResult, directory: Path) -> list[Path]:
    """The figures the results' registered problem draws (its ``figures``
    hook), or nothing when it has none."""
    from gepjax.task import make_task

    try:
        task = tomllib.loads(result.config_toml).get("task", "wallfollow")
    except tomllib.TOMLDecodeError:
        return []
    hook = make_task(task).hook("figures")
    return list(hook(result, directory) or ()) if hook is not None else []


def _config_name(text: str) -> str | None:
    try:
        return tomllib.loads(text).get("name")
    except (tomllib.TOMLDecodeError, AttributeError):
        return None


def _index(result: SweepResult, comps: dict[str, stats.Comparison], extra: list[Path], d: Path) -> str:
    name = result.meta.get("name") or _config_name(result.config_toml) or d.name
    lines = [f"# Results: {name}", ""]
    facts = {k: result.meta[k] for k in ("wall_time_s", "machine", "device", "command", "date") if k in result.meta}
    if facts:
        lines += [f"- {k}: {v}" for k, v in facts.items()] + [""]
    lines += [f"{len(result.variants)} variant(s), {len(result.rooms)} room(s), {result.n_runs} run(s) of "
              f"{result.n_generations} generation(s).", "", "## Success rates (Table IV)", "", result.success_table("md"),
              "## Fitness over generations (Figures 5-7)", "", "![best fitness](fitness_best.png)", "",
              "![mean fitness](fitness_mean.png)", "", "## Rankings (Figure 8)", ""]
    for m, c in comps.items():
        if c.friedman is not None:
            lines.append(f"- {c.description}: Friedman p = {stats.format_p(c.friedman.pvalue)}; ranks "
                         + ", ".join(f"{lab} {r:.2f}" for lab, r in sorted(zip(c.labels, c.average_ranks), key=lambda t: t[1])))
        else:
            lines.append(f"- {c.description}: " + ("; ".join(c.notes) or "no Friedman test"))
    lines += ["", "Details: [stats.md](stats.md); best chromosomes: [best_chromosomes.md](best_chromosomes.md).", ""]
    if extra:
        lines += ["## More", ""]
        for p in extra:
            rel = os.path.relpath(p, d)
            lines.append(f"![{rel}]({rel})" if p.suffix.lower() in (".png", ".svg", ".jpg", ".gif") else f"- [{rel}]({rel})")
        lines.append("")
    return "\n".join(lines)


__all__ = ["report", "plot_curves", "plot_cd", "write_stats", "ExtraHook"]
