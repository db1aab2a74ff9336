"""Reports refuse damaged results folders and tell the truth: quantile bands
that never leave the data, critical-difference diagrams and statistics
tables that name their measure, axis and test, and a report.md free of
wall times, dates and machine names.  Synthetic results only (no sweep)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from scipy import stats as sps

from gepjax.errors import UserError
from gepjax.experiments import report as rep
from gepjax.experiments import stats
from gepjax.experiments.results import SweepResult

MAXIMA = np.array([72.0, 76.0])


def _skewed(V=3, R=2, N=10, G=8, seed=0) -> SweepResult:
    """Most runs reach the room's maximum, a few stay far below: the data
    where a mean +- std band rises above the maximum."""
    rng = np.random.default_rng(seed)
    best = np.empty((V, R, N, G))
    for r in range(R):
        ramp = np.linspace(0.2, 1.0, G)
        best[:, r] = MAXIMA[r] * np.minimum(1.0, ramp * 1.5)
        low = rng.random((V, N)) < 0.2
        best[:, r][low] = rng.uniform(0.0, 10.0, (int(low.sum()), G))
    best = np.maximum.accumulate(best, axis=-1)
    mean = best - rng.uniform(0, 500, best.shape) ** 1.5
    return SweepResult.from_history(
        [f"v{i}" for i in range(V)],
        ["env1", "env2"][:R],
        best,
        mean,
        MAXIMA[:R],
        meta={"wall_time_s": 12.5, "machine": "host-xyz", "date": "2031-01-02 03:04", "device": "cpu x2"},
    )


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("results") / "good"
    _skewed().save(d)
    return d


@pytest.fixture(scope="module")
def reported(folder, tmp_path_factory):
    """A copy of ``folder`` with its report written (once per module)."""
    d = tmp_path_factory.mktemp("reported") / "good"
    shutil.copytree(folder, d)
    rep.report(d, extra=[])
    return d


def _copy(folder, tmp_path, name="copy"):
    d = tmp_path / name
    shutil.copytree(folder, d)
    return d


# --------------------------------------------------------------------------
# Bands


def test_bands_are_quantiles_of_the_runs():
    rng = np.random.default_rng(1)
    x = rng.standard_exponential((5, 7)) * -30.0 + 72.0  # skewed, 5 runs
    s = np.sort(x, axis=0)
    lo, mid, hi = rep.curve_bands(x, "iqr")
    # With 5 runs the 25th, 50th and 75th percentiles (linear interpolation)
    # are exactly the 2nd, 3rd and 4th smallest values.
    np.testing.assert_allclose([lo, mid, hi], [s[1], s[2], s[3]])
    lo, mid, hi = rep.curve_bands(x, "minmax")
    np.testing.assert_allclose([lo, mid, hi], [s[0], s[2], s[4]])
    with pytest.raises(ValueError, match="band"):
        rep.curve_bands(x, "std")


def test_no_band_leaves_the_data(folder):
    res = SweepResult.load(folder)
    # The regression this guards: mean + std of these runs exceeds the maximum.
    final = res.best_fitness[:, :, :, -1]
    assert np.any(final.mean(axis=2) + final.std(axis=2, ddof=1) > MAXIMA[None, :] + 1e-9)
    for which, data in (("best", res.best_fitness), ("mean", res.mean_fitness)):
        for band in rep.BANDS:
            fig = rep.curves_figure(res, which, band=band)
            axes = [a for a in fig.axes if a.collections]
            assert len(axes) == len(res.rooms)
            for r, ax in enumerate(axes):
                polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
                assert len(polys) == len(res.variants)
                lo, hi = np.nanmin(data[:, r]), np.nanmax(data[:, r])
                for poly in polys:
                    y = np.concatenate([p.vertices[:, 1] for p in poly.get_paths()])
                    assert y.max() <= hi + 1e-9 and y.min() >= lo - 1e-9, (which, band, r)
                if which == "best":
                    assert hi <= MAXIMA[r]  # and so every band stays under the room's maximum


def test_the_default_band_is_the_interquartile_range(reported):
    d = reported
    res = SweepResult.load(d)
    title = rep.curves_figure(res, "best").get_suptitle()
    assert "median" in title and "interquartile range" in title
    assert "min to max" in rep.curves_figure(res, "best", band="minmax").get_suptitle()
    with pytest.raises(ValueError, match="band"):
        rep.report(d, extra=[], band="std")


def _ticks_hold_zero_and_the_maximum(ax, top):
    ticks = list(ax.get_yticks())
    lo, hi = ax.get_ylim()
    assert 0.0 in ticks and top in ticks, (ax.get_title(), ticks)
    assert lo < 0.0 < hi and lo < top < hi  # both visible
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert "0" in labels and f"{top:g}" in labels, labels


def _outlier_result() -> SweepResult:
    """Best fitness between 8 and 75 in every quantile, one run of one
    variant far below (-5000): the data on which a scale chosen from every
    run's values turned symlog with no tick at 0 or the maximum.  Variants 0
    and 1 share one curve."""
    V, R, N, G = 3, 2, 10, 12
    g = np.linspace(0.0, 1.0, G)
    best = np.empty((V, R, N, G))
    for r in range(R):
        best[0, r] = best[1, r] = 8.0 + 43.0 * g
        best[2, r] = 8.0 + (MAXIMA[r] - 8.0) * g
    best[2, 0, 3, :2] = -5000.0
    mean = best - 3000.0
    return SweepResult.from_history(["hyperbolic", "logistic", "ramp"], ["env1", "env2"], best, mean, MAXIMA)


def test_the_scale_follows_what_is_drawn_with_ticks_at_zero_and_the_maximum():
    res = _outlier_result()
    fig = rep.curves_figure(res, "best")
    for r, ax in enumerate(fig.axes[: len(res.rooms)]):
        assert ax.get_yscale() == "linear"  # one run's dip below -720 is not drawn: the quantiles are
        assert "symlog" not in ax.get_ylabel()
        _ticks_hold_zero_and_the_maximum(ax, MAXIMA[r])
    mean = rep.curves_figure(res, "mean")  # every quantile near -3000: symlog, and labelled so
    for r, ax in enumerate(mean.axes[: len(res.rooms)]):
        assert ax.get_yscale() == "symlog" and "symlog scale" in ax.get_ylabel()
        _ticks_hold_zero_and_the_maximum(ax, MAXIMA[r])
        assert min(ax.get_yticks()) <= -1000.0  # and the penalties have their decades


def test_ticks_hold_zero_and_the_maximum_on_skewed_results(folder):
    res = SweepResult.load(folder)
    for which in ("best", "mean"):
        for band in rep.BANDS:
            fig = rep.curves_figure(res, which, band=band)
            for r, ax in enumerate(fig.axes[: len(res.rooms)]):
                _ticks_hold_zero_and_the_maximum(ax, MAXIMA[r])
                assert (ax.get_yscale() == "symlog") == ("symlog scale" in ax.get_ylabel())


def test_a_line_hidden_under_another_is_named_and_marked():
    res = _outlier_result()
    fig = rep.curves_figure(res, "best")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["hyperbolic (overlaps logistic in env1, env2)", "logistic", "ramp", "room maximum"]
    ax = fig.axes[0]
    markers = [ln for ln in ax.get_lines() if ln.get_linestyle() == "None"]
    assert len(markers) == 3 and len({ln.get_marker() for ln in markers}) == 3
    # the hidden line's markers fall between the other's and are drawn above every line
    first, second = (set(np.arange(12)[ln.get_markevery()[0] :: ln.get_markevery()[1]]) for ln in markers[:2])
    assert first and not first <= second
    assert min(ln.get_zorder() for ln in markers) > max(
        ln.get_zorder() for ln in ax.get_lines() if ln.get_linestyle() != "None"
    )


def test_the_report_says_what_it_draws_unless_quiet(folder, tmp_path, capsys):
    d = _copy(folder, tmp_path)
    capsys.readouterr()
    rep.report(d, extra=[lambda result, directory: rep.status("drawing the hook's figures ...") or []])
    err = capsys.readouterr().err.splitlines()
    assert (
        err[0] == f"gepjax: writing the report of {d}: 4 figures (fitness over generations, critical differences) "
        "and the statistics ..."
    )
    assert err[1:] == ["gepjax: drawing the hook's figures ..."]
    rep.report(d, extra=[lambda result, directory: rep.status("drawing ...") or []], progress=False)
    assert capsys.readouterr().err == ""
    rep.status("outside a report")  # no report running: silent
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------
# Critical-difference diagrams and the statistics table


def test_cd_diagram_names_measure_and_axis(folder):
    comps = stats.compare_result(SweepResult.load(folder))
    for m, c in comps.items():
        texts = " ".join(t.get_text() for t in rep.cd_figure(c).axes[0].texts)
        assert "average rank" in texts and "lower is better" in texts
        assert stats.MEASURES[m] in texts and "CD" in texts


def _pairs_table(md: str) -> list[dict[str, str]]:
    lines = [x for x in md.splitlines() if x.startswith("| ")]
    start = next(i for i, x in enumerate(lines) if x.startswith("| pair"))
    header = [h.strip() for h in lines[start].strip("|").split("|")]
    rows = []
    for x in lines[start + 1 :]:
        if " vs " not in x:
            break
        rows.append(dict(zip(header, (c.strip() for c in x.strip("|").split("|")))))
    return rows


def test_stats_table_labels_each_decision_with_its_test(folder):
    res = SweepResult.load(folder)
    table, _ = stats.blocks(res, "best")
    c = stats.compare(table, res.variants, measure="best", description="final best")
    rows = _pairs_table(c.to_markdown())
    assert rows and {"Wilcoxon p (Holm)", "differ by Wilcoxon-Holm", "Nemenyi p", "differ by Nemenyi"} <= set(rows[0])
    # Independent truth: scipy's Wilcoxon, Holm's correction by hand, Nemenyi's CD.
    k, n = table.shape[1], table.shape[0]
    ranks = sps.rankdata(-table, axis=1).mean(axis=0)
    raw = []
    for i in range(k):
        for j in range(i + 1, k):
            d = table[:, i] - table[:, j]
            raw.append(1.0 if np.all(d == 0) else sps.wilcoxon(table[:, i], table[:, j]).pvalue)
    order = np.argsort(raw)
    holm = np.empty(len(raw))
    running = 0.0
    for pos, idx in enumerate(order):
        running = max(running, min(1.0, (len(raw) - pos) * raw[idx]))
        holm[idx] = running
    cd = stats.nemenyi_q(k) * np.sqrt(k * (k + 1) / (6.0 * n))
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    for row, (i, j), h in zip(rows, pairs, holm):
        assert row["differ by Wilcoxon-Holm"] == ("yes" if h < 0.05 else "no")
        assert row["differ by Nemenyi"] == ("yes" if abs(ranks[i] - ranks[j]) > cd else "no")


def test_stats_md_says_lower_rank_is_better(reported):
    text = (reported / "stats.md").read_text()
    assert "average rank (1 = best)" in text and "lower rank is better" in text
    assert "Holm" in text and "Nemenyi" in text


# --------------------------------------------------------------------------
# report.md


def test_report_md_has_no_wall_time_date_or_machine(reported, tmp_path):
    index = (reported / "report.md").read_text()
    for fact in ("12.5", "host-xyz", "2031", "wall_time", "machine:", "cpu x2"):
        assert fact not in index, fact
    assert "[run.json](run.json)" in index
    d = _copy(reported, tmp_path)
    (d / "run.json").unlink()
    rep.report(d, extra=[])
    assert "run.json" not in (d / "report.md").read_text()


def test_report_md_is_the_same_for_two_runs_of_one_config(reported, tmp_path):
    # Another run of the same config: other wall time, machine and date.
    b = _copy(reported, tmp_path, reported.name)
    (b / "run.json").write_text(json.dumps({"wall_time_s": 99.0, "machine": "other", "date": "1999"}))
    rep.report(b, extra=[])
    for name in ("report.md", "stats.md", "stats.json", "success.md", "success.csv"):
        assert (reported / name).read_bytes() == (b / name).read_bytes(), name


# --------------------------------------------------------------------------
# Damaged folders


def test_a_good_folder_passes(folder):
    s = rep.check_results_folder(folder)
    assert s["variants"] == ["v0", "v1", "v2"] and s["generations"] == 8


def _edit_summary(d, **kw):
    s = json.loads((d / "summary.json").read_text())
    s.update(kw)
    (d / "summary.json").write_text(json.dumps(s))


@pytest.mark.parametrize(
    "damage, names",
    [
        ("truncate_rows", ("history.csv", "240 of the 480 rows", "first missing")),
        ("truncate_mid_row", ("history.csv", "row ", "columns")),
        ("no_history", ("history.csv", "missing")),
        ("generations_up", ("history.csv", "480 of the 540 rows", "9 generations")),
        ("generations_down", ("history.csv", "generation 6", "generations = 6")),
        ("runs_down", ("history.csv", "run 9", "runs = 9")),
        ("rooms_dropped", ("history.csv", "room 'env2'")),
        ("variant_renamed", ("history.csv", "variant 'v2'")),
        ("not_json", ("summary.json", "not valid JSON")),
        ("no_summary", ("summary.json", "not a results folder")),
    ],
)
def test_a_damaged_folder_is_refused_naming_file_and_row(folder, tmp_path, damage, names):
    d = _copy(folder, tmp_path)
    hist = (d / "history.csv").read_text()
    lines = hist.splitlines(keepends=True)
    if damage == "truncate_rows":
        (d / "history.csv").write_text("".join(lines[:241]))
    elif damage == "truncate_mid_row":
        (d / "history.csv").write_text(hist[: len(hist) // 3])
    elif damage == "no_history":
        (d / "history.csv").unlink()
    elif damage == "generations_up":
        _edit_summary(d, generations=9)
    elif damage == "generations_down":
        s = json.loads((d / "summary.json").read_text())
        for v in s["results"].values():
            for cell in v.values():
                cell["first_success"] = [min(g, 5) for g in cell["first_success"]]
        s["generations"] = 6
        (d / "summary.json").write_text(json.dumps(s))
    elif damage == "runs_down":
        s = json.loads((d / "summary.json").read_text())
        for v in s["results"].values():
            for cell in v.values():
                cell["first_success"] = cell["first_success"][:9]
        s["runs"] = 9
        (d / "summary.json").write_text(json.dumps(s))
    elif damage == "rooms_dropped":
        _edit_summary(d, rooms=["env1"])
    elif damage == "variant_renamed":
        s = json.loads((d / "summary.json").read_text())
        s["variants"] = ["v0", "v1", "w2"]
        s["results"]["w2"] = s["results"].pop("v2")
        (d / "summary.json").write_text(json.dumps(s))
    elif damage == "not_json":
        (d / "summary.json").write_text('{"variants": ')
    elif damage == "no_summary":
        (d / "summary.json").unlink()
    before = sorted(p.name for p in d.iterdir())
    with pytest.raises(rep.ResultsFolderError) as e:
        rep.report(d, extra=[])
    assert isinstance(e.value, UserError) and "\n" not in str(e.value)
    for text in names:
        assert text in str(e.value), (text, str(e.value))
    assert sorted(p.name for p in d.iterdir()) == before  # nothing written


def test_refused_before_any_file_is_written(folder, tmp_path):
    d = _copy(folder, tmp_path)
    for name in ("report.md", "stats.md", "fitness_best.png"):
        assert not (d / name).exists()
    (d / "history.csv").write_text((d / "history.csv").read_text() + "v0,env1,0,0,1.0,1.0\n")
    with pytest.raises(rep.ResultsFolderError, match=r"row 482 repeats variant 'v0', room 'env1', run 0"):
        rep.report(d, extra=[])
    assert not (d / "report.md").exists()
