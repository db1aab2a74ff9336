"""Reports of a results folder: Table IV, Figures 5-7 and Figure 8 of the
paper (section V), as Markdown, CSV and PNG.

``report(dir)`` reads the folder with the results' one reader
(:func:`~gepjax.experiments.results.read_results`: a damaged, truncated or
edited folder is refused in one line naming the file and row) and adds to
what :meth:`~gepjax.experiments.results.SweepResult.save` wrote (every file
written atomically):

- ``success.md`` / ``success.csv``: the success-rate table (Table IV).
- ``fitness_best.png`` / ``fitness_mean.png``: best and mean population
  fitness over generations, one panel per room, one line per variant: the
  median over runs, with a band of quantiles across runs (``band="iqr"``,
  the interquartile range, or ``band="minmax"``), so that no band leaves
  what the runs hold (a mean +- std band over skewed fitness would rise
  above the room's maximum); the room's maximum dashed.
- ``stats.md`` / ``stats.json``: Friedman's test with (room, run) blocks and
  variants as treatments on the final best fitness and on the mean fitness
  (Figure 8's two panels; :data:`gepjax.experiments.stats.MEASURES`), average
  ranks, Nemenyi's CD, pairwise Wilcoxon signed-rank tests with Holm's
  correction; each decision is labelled with its test.
- ``cd_best.png`` / ``cd_mean.png``: critical-difference diagrams (Figure 8:
  average ranks, 1 = best; a bold bar joins variants that Nemenyi's test
  does not tell apart), titled with the measure ranked.
- ``report.md``: an index of all of it.  It holds no wall time, date or
  machine (they change between two runs of one config): ``run.json`` does,
  and ``report.md`` links it.

Figures use matplotlib's object API (``matplotlib.figure.Figure``) and never
pyplot, so no backend or display is needed and no global state changes.

Hooks: ``report(dir)`` also asks the results' problem (the config's
registered ``task``) for its ``figures`` hook (the robot: the best
controller's trajectory in each room) and lists what it writes in
``report.md``; ``report(dir, extra=[fn, ...])`` calls every ``fn(result,
directory) -> iterable of paths`` instead.
"""

from __future__ import annotations

import contextvars
import json
import math
import os
import sys
import warnings
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from gepjax.experiments import stats
from gepjax.experiments.results import ResultsFolderError, SweepResult, check_results_folder, read_results
from gepjax.experiments.safeio import atomic_path, atomic_write_text

ExtraHook = Callable[[SweepResult, Path], Iterable[os.PathLike | str]]
_STATUS: contextvars.ContextVar = contextvars.ContextVar("gepjax_report_status", default=None)


def status(message: str) -> None:
    """One status line of the report being written, on stderr (nothing when
    :func:`report` runs with ``progress=False``, or outside a report): the
    problem's ``figures`` hook says with it what it draws."""
    if _STATUS.get() is not None:
        from gepjax.experiments import status as _status  # the command's --quiet silences it too

        _status.status(message)


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20" if n <= 20 else "viridis"]
    return [cmap(i if n <= 20 else i / max(1, n - 1)) for i in range(n)]


BANDS = {
    "iqr": ("median", "interquartile range", (25.0, 50.0, 75.0)),
    "minmax": ("median", "min to max", (0.0, 50.0, 100.0)),
}


def curve_bands(x: np.ndarray, band: str = "iqr") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The line and band of one variant's curve: quantiles over runs, so the
    band never leaves the data (a mean +- std band of skewed fitness rises
    above the room's maximum).

    Args:
        x: ``(runs, G)`` fitness; NaN (a missing value) is ignored.
        band: ``"iqr"`` (median, 25th-75th percentile) or ``"minmax"``
            (median, min-max).

    Returns:
        ``lo, mid, hi``, each ``(G,)``, with ``min <= lo <= mid <= hi <= max``
        of the runs at every generation (NaN where every run is NaN).
    """
    if band not in BANDS:
        raise ValueError(f"band must be one of {tuple(BANDS)}, got {band!r}")
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN generations give NaN (a gap)
        lo, mid, hi = np.nanpercentile(np.asarray(x, np.float64), BANDS[band][2], axis=0)
    return lo, mid, hi


def plot_curves(result: SweepResult, which: str, path: str | os.PathLike, *, band: str = "iqr") -> Path:
    """Write :func:`curves_figure` as a PNG (atomically).

    Args:
        result: the results.
        which: ``"best"`` or ``"mean"``.
        path: the PNG to write.
        band: ``"iqr"`` or ``"minmax"``.

    Returns:
        ``path``.
    """
    return _save_figure(curves_figure(result, which, band=band), Path(path))


def curves_figure(result: SweepResult, which: str, *, band: str = "iqr") -> Figure:
    """Fitness over generations (Figures 5-7): one panel per room, one line
    per variant, the median over runs, with a band of quantiles across runs
    (:func:`curve_bands`: ``"iqr"`` the interquartile range, ``"minmax"``
    the range), so no band leaves what the runs hold.  The room's maximum is
    dashed.

    The y-scale follows what is drawn (:func:`fitness_scale`): linear, or
    symmetric-logarithmic (labelled so) when the drawn lines and bands reach
    large penalties.  Every panel has ticks at 0 and at the room's maximum.
    Each variant has its own marker, staggered between variants, and a
    legend entry naming the variants whose line it hides under.

    Args:
        result: the results.
        which: ``"best"`` (best of generation) or ``"mean"`` (mean
            population fitness).
        band: ``"iqr"`` or ``"minmax"``.

    Returns:
        The matplotlib :class:`~matplotlib.figure.Figure`: ``fig.axes`` are
        the rooms' panels, in order.
    """
    if which not in ("best", "mean"):
        raise ValueError(f"which must be 'best' or 'mean', got {which!r}")
    if band not in BANDS:
        raise ValueError(f"band must be one of {tuple(BANDS)}, got {band!r}")
    data = result.best_fitness if which == "best" else result.mean_fitness  # (V, R, runs, G)
    V, R, N, G = data.shape
    gens = np.arange(G)
    width = 5.0 * R + 1.0
    fig = Figure(figsize=(width, 3.9), layout="constrained")
    axes = fig.subplots(1, R, squeeze=False, sharey=False)[0]
    colors = _colors(V)
    step = max(V, G // 8)  # markers every `step` generations, each variant offset by step / V
    hidden: dict[int, dict[int, list[str]]] = {}  # hidden line -> the line over it -> rooms
    for r, ax in enumerate(axes):
        curves = [curve_bands(data[v, r], band) for v in range(V)]
        top = float(result.max_fitness[r])
        drawn = np.concatenate([np.ravel(c) for c in curves] + [[top]])
        linthresh = fitness_scale(drawn, top)
        if linthresh is not None:
            ax.set_yscale("symlog", linthresh=linthresh)
        for v, (lo, mid, hi) in enumerate(curves):
            ax.plot(gens, mid, color=colors[v], lw=1.5, zorder=2)
            # markers above every line, staggered, so a line hidden under another still shows its own
            ax.plot(
                gens,
                mid,
                color=colors[v],
                ls="",
                marker=MARKERS[v % len(MARKERS)],
                ms=5,
                mfc="white",
                markevery=((v * step // V) % G, step),
                zorder=3,
            )
            if N > 1:
                ax.fill_between(gens, lo, hi, color=colors[v], alpha=0.18, lw=0)
        for v, w in _hidden_lines([c[1] for c in curves], ax):
            hidden.setdefault(v, {}).setdefault(w, []).append(result.rooms[r])
        ax.axhline(top, color="0.3", ls="--", lw=0.8)
        name = "best fitness" if which == "best" else "mean population fitness"
        _fitness_axis(ax, drawn, top, linthresh, name)
        ax.set_title(f"{result.rooms[r]} (max {top:g})")
        ax.set_xlabel("generation")
        ax.grid(alpha=0.3)
    line, spread, _ = BANDS[band]
    what = "Best fitness of each generation" if which == "best" else "Mean population fitness"
    fig.suptitle(f"{what}: {line} of {N} run(s)" + (f", band = {spread} across runs" if N > 1 else ""))
    handles = [
        Line2D(
            [],
            [],
            color=colors[v],
            lw=1.5,
            marker=MARKERS[v % len(MARKERS)],
            ms=5,
            mfc="white",
            label=result.variants[v] + _overlap_note(result.variants, hidden.get(v, {})),
        )
        for v in range(V)
    ]
    handles.append(Line2D([], [], color="0.3", ls="--", lw=0.8, label="room maximum"))
    # as many legend columns as fit the width (a "small" character is about 4.6 points), a row 0.22 inch
    longest = max(len(h.get_label()) for h in handles)
    ncol = max(1, min(3, len(handles), int(width * 72 // (4.6 * longest + 40))))
    fig.set_size_inches(width, 3.9 + 0.22 * math.ceil(len(handles) / ncol))
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize="small", frameon=False)
    return fig


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">")


def fitness_scale(drawn: np.ndarray, top: float) -> float | None:
    """The y-scale of a fitness panel, chosen from what it draws: ``None``
    (linear), or the ``linthresh`` of a symmetric-logarithmic axis when the
    drawn lines and bands fall below ten times the room's maximum (mean
    fitness with -1000 per wandering step), linear up to the decade above
    the maximum so that the success region stays readable.  A single run far
    below the rest does not count: only the plotted quantiles do."""
    finite = np.asarray(drawn, np.float64)
    finite = finite[np.isfinite(finite)]
    scale = max(1.0, abs(top))
    if finite.size and finite.min() < -10.0 * scale:
        return 10.0 ** math.ceil(math.log10(scale))
    return None


def _fitness_axis(ax, drawn: np.ndarray, top: float, linthresh: float | None, name: str) -> None:
    """Limits holding 0, the maximum and everything drawn; ticks at 0 and the
    maximum, plus the scale's own ticks that keep clear of them; the label
    saying when the scale is not linear."""
    finite = np.asarray(drawn, np.float64)
    finite = finite[np.isfinite(finite)]
    lo, hi = min(0.0, top, finite.min(initial=0.0)), max(0.0, top, finite.max(initial=0.0))
    tr = ax.yaxis.get_transform()
    a, b = tr.transform(np.array([lo, hi], np.float64))
    pad = 0.05 * (b - a) if b > a else 1.0
    ax.set_ylim(*tr.inverted().transform(np.array([a - pad, b + pad])))
    ymin, ymax = ax.get_ylim()
    span = tr.transform(np.array([ymax]))[0] - tr.transform(np.array([ymin]))[0]
    forced = np.array([0.0, top])
    auto = np.asarray([t for t in ax.yaxis.get_major_locator()() if ymin <= t <= ymax and t not in forced])
    if auto.size:  # a tick label needs about 8 % of the panel's height to itself
        gap = np.abs(tr.transform(auto)[:, None] - tr.transform(forced)[None, :]).min(axis=1)
        auto = auto[gap > 0.08 * span]
    ax.set_yticks(np.unique(np.concatenate([auto, forced])))
    ax.yaxis.set_major_formatter(FuncFormatter(_tick_label))
    ax.set_ylim(ymin, ymax)
    ax.set_ylabel(name if linthresh is None else f"{name}\n(symlog scale: linear within ±{linthresh:g})")


def _tick_label(value: float, _pos=None) -> str:
    """``0``, ``72``, ``-100``, ``-10^3`` (a power of ten of 1000 or more as a power)."""
    if value == 0:
        return "0"
    e = math.log10(abs(value))
    if abs(value) >= 1000 and abs(e - round(e)) < 1e-9:
        return f"${'-' if value < 0 else ''}10^{{{round(e)}}}$"
    return f"{value:g}".replace("-", "\N{MINUS SIGN}")


def _overlap_note(variants: Sequence[str], over: dict[int, list[str]]) -> str:
    """`` (overlaps b in env1, env2)``, `` (overlaps b in env1, and 2 more
    variants)`` (the one line over it in the most rooms) or ``""``."""
    if not over:
        return ""
    w = max(sorted(over), key=lambda k: len(over[k]))
    more = f", and {len(over) - 1} more variant{'s' if len(over) > 2 else ''}" if len(over) > 1 else ""
    return f" (overlaps {variants[w]} in {', '.join(over[w])}{more})"


def _hidden_lines(mids: list[np.ndarray], ax) -> list[tuple[int, int]]:
    """``(v, w)`` for each line ``v`` that line ``w``, drawn after it, covers
    over at least half of its generations (within 0.5 % of the panel's
    height on its scale)."""
    tr = ax.yaxis.get_transform()
    ys = [tr.transform(np.asarray(m, np.float64)) for m in mids]
    finite = np.concatenate([y[np.isfinite(y)] for y in ys] + [np.zeros(1)])
    tol = 0.005 * max(finite.max() - finite.min(), 1e-12)
    out = []
    for v in range(len(ys)):
        for w in range(v + 1, len(ys)):
            ok = np.isfinite(ys[v]) & np.isfinite(ys[w])
            if ok.any() and (np.abs(ys[v] - ys[w])[ok] <= tol).mean() >= 0.5:
                out.append((v, w))
    return out


def _save_figure(fig: Figure, path: Path, **kw) -> Path:
    """Write a figure atomically (a crash leaves the old PNG or the new one)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png", **kw)
    return path


def plot_cd(comparison: stats.Comparison, path: str | os.PathLike) -> Path:
    """Write :func:`cd_figure` as a PNG (atomically).

    Args:
        comparison: a :class:`~gepjax.experiments.stats.Comparison` with a CD.
        path: the PNG to write.

    Returns:
        ``path``.
    """
    return _save_figure(cd_figure(comparison), Path(path), bbox_inches="tight")


def cd_figure(comparison: stats.Comparison) -> Figure:
    """A critical-difference diagram (Demšar 2006, Figure 8 of the paper).

    The axis is the average Friedman rank of each variant over the (room,
    run) blocks (1 = best, at the left; lower is better), each variant's
    name joined to its rank, and a bold bar under every group of variants
    whose ranks lie within Nemenyi's CD (not significantly different at
    ``alpha``).  The title names the measure ranked.

    Args:
        comparison: a :class:`~gepjax.experiments.stats.Comparison` with a CD.

    Returns:
        The matplotlib :class:`~matplotlib.figure.Figure`.
    """
    labels, ranks = comparison.labels, np.asarray(comparison.average_ranks, float)
    k = len(labels)
    order = np.argsort(ranks, kind="stable")
    left, right = order[: (k + 1) // 2], order[(k + 1) // 2 :][::-1]
    n_rows = max(len(left), len(right))
    y_axis, step = 0.0, 0.5
    y0 = -0.45 - 0.3 * len(comparison.groups)  # first label row, under the group bars
    bottom = y0 - step * (n_rows - 1) - 0.35
    top_y = 1.75
    fig = Figure(figsize=(7.0, 0.55 * (top_y - bottom)))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    lo_x, hi_x = 1.0, float(max(k, 2))
    ax.set_xlim(lo_x - 0.25 * (hi_x - lo_x) - 0.8, hi_x + 0.25 * (hi_x - lo_x) + 0.8)
    ax.set_ylim(bottom, top_y)
    ax.plot([lo_x, hi_x], [y_axis, y_axis], color="k", lw=1)
    for t in range(1, int(hi_x) + 1):
        ax.plot([t, t], [y_axis, y_axis + 0.1], color="k", lw=1)
        ax.text(t, y_axis + 0.18, str(t), ha="center", va="bottom", fontsize=9)
    ax.text(
        (lo_x + hi_x) / 2,
        y_axis + 0.45,
        "average rank (1 = best; lower is better)",
        ha="center",
        va="bottom",
        fontsize=9,
    )
    if comparison.cd is not None:
        cd = comparison.cd
        ax.plot([lo_x, lo_x + cd], [1.0, 1.0], color="k", lw=1.5)
        for x in (lo_x, lo_x + cd):
            ax.plot([x, x], [0.93, 1.07], color="k", lw=1)
        ax.text(
            lo_x + cd / 2,
            1.1,
            f"Nemenyi CD = {cd:.2f} (alpha = {comparison.alpha:g})",
            ha="left" if cd < 1.0 else "center",
            va="bottom",
            fontsize=9,
        )
    ax.text(
        (ax.get_xlim()[0] + ax.get_xlim()[1]) / 2,
        top_y - 0.05,
        f"Friedman ranks of {comparison.description}",
        ha="center",
        va="top",
        fontsize=9.5,
        weight="bold",
    )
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
            ax.text(
                x_end + (-0.08 if side == "left" else 0.08),
                y,
                f"{labels[i]} ({ranks[i]:.2f})",
                ha="right" if side == "left" else "left",
                va="center",
                fontsize=9,
            )
    ax.set_axis_off()
    return fig


def write_stats(
    result: SweepResult, directory: str | os.PathLike, *, alpha: float = 0.05
) -> tuple[dict[str, stats.Comparison], list[Path]]:
    """``stats.md``, ``stats.json`` and the CD diagrams of Figure 8."""
    d = Path(directory)
    comps = stats.compare_result(result, alpha=alpha)
    written = []
    lines = [
        "# Statistical comparison (Friedman's test, Figure 8)",
        "",
        "Blocks: every (room, run) pair (run r of every variant shares one random stream, so runs are paired); "
        "treatments: the variants; rank 1 = highest fitness (lower rank is better), ties share the average "
        "rank. Post-hoc, two tests, each with its own decision: Nemenyi's test on the average ranks (critical "
        "difference CD; the CD diagrams), and Wilcoxon's signed-rank test on every pair with Holm's "
        "correction for the number of pairs.",
        "",
    ]
    for m, c in comps.items():
        lines.append(c.to_markdown())
        if c.cd is not None:
            written.append(plot_cd(c, d / f"cd_{m}.png"))
            lines += [f"![critical-difference diagram: average ranks of {c.description}](cd_{m}.png)", ""]
    atomic_write_text(d / "stats.md", "\n".join(lines).rstrip() + "\n")
    payload = {"alpha": alpha, "measures": stats.MEASURES, "comparisons": {m: c.to_dict() for m, c in comps.items()}}
    atomic_write_text(d / "stats.json", json.dumps(payload, indent=2, allow_nan=False) + "\n")
    return comps, [d / "stats.md", d / "stats.json", *written]


def report(
    results_dir: str | os.PathLike,
    *,
    extra: Sequence[ExtraHook] | None = None,
    alpha: float = 0.05,
    band: str = "iqr",
    progress: bool = True,
) -> list[Path]:
    """Write the report files of a results folder (see the module docstring).

    The folder is read and checked first (:func:`check_results_folder`): a damaged or
    incomplete one is refused, naming the file and row, before anything is
    written.

    Args:
        results_dir: the folder a sweep wrote.
        extra: hooks ``fn(result, directory) -> paths`` run after the
            standard files (default: the problem's ``figures`` hook).
        alpha: the significance level of the tests.
        band: the band of the fitness curves, ``"iqr"`` or ``"minmax"``.
        progress: status lines on stderr while it draws (``False``: silent).

    Returns:
        The paths written.

    Raises:
        ResultsFolderError: the folder is missing, incomplete or inconsistent.
    """
    if band not in BANDS:
        raise ValueError(f"band must be one of {tuple(BANDS)}, got {band!r}")
    token = _STATUS.set(sys.stderr if progress else None)
    try:
        return _report(Path(results_dir), extra, alpha, band)
    finally:
        _STATUS.reset(token)


def _report(d: Path, extra: Sequence[ExtraHook] | None, alpha: float, band: str) -> list[Path]:
    result = read_results(d)
    status(
        f"writing the report of {d}: {2 + 2 * (len(result.variants) > 1)} figures (fitness over generations, "
        "critical differences) and the statistics ..."
    )
    written: list[Path] = []
    for fmt in ("md", "csv"):
        written.append(atomic_write_text(d / f"success.{fmt}", result.success_table(fmt)))
    figures = [plot_curves(result, w, d / f"fitness_{w}.png", band=band) for w in ("best", "mean")]
    written += figures
    comps, stat_files = write_stats(result, d, alpha=alpha)
    written += stat_files
    extra_files: list[Path] = []
    if extra is None:
        extra = [problem_figures]
        status(
            f"writing the report: the problem's figures of {len(result.variants)} variant(s) x "
            f"{len(result.rooms)} room(s) ..."
        )
    for hook in extra:
        extra_files += [Path(p) for p in hook(result, d) or ()]
    written += extra_files
    written.append(atomic_write_text(d / "report.md", _index(result, comps, extra_files, d)))
    return written


def problem_figures(result: SweepResult, directory: Path) -> list[Path]:
    """The figures the results' registered problem draws (its ``figures``
    hook), or nothing when it has none."""
    from gepjax.task import make_problem

    if not (Path(directory) / "config.toml").is_file():
        warnings.warn(
            f"{Path(directory) / 'config.toml'} is missing: the problem's figures (trajectories) are skipped",
            stacklevel=2,
        )
        return []
    try:
        task = tomllib.loads(result.config_toml).get("task", "wallfollow")
    except tomllib.TOMLDecodeError:
        return []
    hook = make_problem(task).hook("figures")
    return list(hook(result, directory) or ()) if hook is not None else []


def _config_name(text: str) -> str | None:
    try:
        return tomllib.loads(text).get("name")
    except (tomllib.TOMLDecodeError, AttributeError):
        return None


def _index(result: SweepResult, comps: dict[str, stats.Comparison], extra: list[Path], d: Path) -> str:
    name = result.meta.get("name") or _config_name(result.config_toml) or d.name
    # Wall times, dates, machines and devices differ between two runs of the
    # same config: they live in run.json, so that report.md depends on the
    # results alone.
    lines = [f"# Results: {name}", ""]
    lines += [
        f"{len(result.variants)} variant(s), {len(result.rooms)} room(s), {result.n_runs} run(s) of "
        f"{result.n_generations} generation(s).",
        "",
        "## Success rates (Table IV)",
        "",
        result.success_table("md"),
        "## Fitness over generations (Figures 5-7)",
        "",
        "![best fitness](fitness_best.png)",
        "",
        "![mean fitness](fitness_mean.png)",
        "",
        "## Rankings (Figure 8)",
        "",
    ]
    for c in comps.values():
        if c.friedman is not None:
            lines.append(
                f"- {c.description}: Friedman p = {stats.format_p(c.friedman.pvalue)}; ranks "
                + ", ".join(f"{lab} {r:.2f}" for lab, r in sorted(zip(c.labels, c.average_ranks), key=lambda t: t[1]))
            )
        else:
            lines.append(f"- {c.description}: " + ("; ".join(c.notes) or "no Friedman test"))
    lines += [
        "",
        "Details: [stats.md](stats.md); best chromosomes: [best_chromosomes.md](best_chromosomes.md)"
        + (
            "; wall and compile times, machine and devices of this run: [run.json](run.json)"
            if (d / "run.json").exists()
            else ""
        )
        + ".",
        "",
    ]
    if extra:
        lines += ["## More", ""]
        for p in extra:
            rel = os.path.relpath(p, d)
            lines.append(
                f"![{rel}]({rel})" if p.suffix.lower() in (".png", ".svg", ".jpg", ".gif") else f"- [{rel}]({rel})"
            )
        lines.append("")
    return "\n".join(lines)


__all__ = [
    "report",
    "status",
    "check_results_folder",
    "ResultsFolderError",
    "curve_bands",
    "BANDS",
    "plot_curves",
    "curves_figure",
    "plot_cd",
    "cd_figure",
    "write_stats",
    "ExtraHook",
]
