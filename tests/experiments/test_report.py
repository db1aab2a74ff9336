"""Statistics (Friedman, ranks, Nemenyi, Wilcoxon/Holm) against scipy, hand
computations and Demšar's published table; the report on small synthetic
results (every file, degenerate inputs, the extra hook)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as sps

from gepjax.experiments import stats
from gepjax.experiments.report import report
from gepjax.experiments.results import SweepResult

# A hand-made table: 4 blocks x 3 treatments, no ties; higher is better.
TABLE = np.array([[3.0, 2.0, 1.0], [5.0, 4.0, 6.0], [9.0, 7.0, 8.0], [1.0, 0.0, 2.0]])
TABLE_RANKS = np.array([[1, 2, 3], [2, 3, 1], [1, 3, 2], [2, 3, 1]], float)


def test_ranks_higher_is_better_and_ties_averaged():
    np.testing.assert_array_equal(stats.rank_blocks(TABLE), TABLE_RANKS)
    tied = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 2.0], [5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(stats.rank_blocks(tied), [[1.5, 1.5, 3], [1, 2.5, 2.5], [2, 2, 2]])
    np.testing.assert_allclose(stats.average_ranks(tied), [1.5, 2.0, 2.5])
    np.testing.assert_allclose(stats.average_ranks(TABLE), [1.5, 2.75, 1.75])


def test_friedman_matches_scipy_and_hand_computation():
    fr = stats.friedman(TABLE)
    ref = sps.friedmanchisquare(*TABLE.T)
    assert fr.statistic == pytest.approx(ref.statistic) and fr.pvalue == pytest.approx(ref.pvalue)
    # By hand: rank sums 6, 11, 7; chi2 = 12/(N k (k+1)) sum R^2 - 3 N (k+1).
    N, k = TABLE.shape
    chi2 = 12.0 / (N * k * (k + 1)) * (6**2 + 11**2 + 7**2) - 3 * N * (k + 1)
    assert chi2 == pytest.approx(3.5) and fr.statistic == pytest.approx(chi2)
    assert fr.pvalue == pytest.approx(math.exp(-3.5 / 2))  # chi2 with 2 df
    assert fr.df == 2
    f = (N - 1) * chi2 / (N * (k - 1) - chi2)
    assert fr.iman_davenport == pytest.approx(f)
    assert fr.iman_davenport_pvalue == pytest.approx(sps.f.sf(f, k - 1, (k - 1) * (N - 1)))


def test_friedman_with_ties_matches_scipy():
    rng = np.random.default_rng(0)
    data = rng.integers(0, 3, (30, 5)).astype(float)
    fr, ref = stats.friedman(data), sps.friedmanchisquare(*data.T)
    assert fr.statistic == pytest.approx(ref.statistic) and fr.pvalue == pytest.approx(ref.pvalue)


@pytest.mark.parametrize(
    "k, q05, q10",
    # Demšar (2006), table 5(a): critical values of the two-tailed Nemenyi test.
    [
        (2, 1.960, 1.645),
        (3, 2.343, 2.052),
        (4, 2.569, 2.291),
        (5, 2.728, 2.459),
        (6, 2.850, 2.589),
        (7, 2.949, 2.693),
        (8, 3.031, 2.780),
        (9, 3.102, 2.855),
        (10, 3.164, 2.920),
    ],
)
def test_nemenyi_q_matches_demsar_table(k, q05, q10):
    # The table prints three decimals, not always rounded (k=3: 2.343 for
    # 2.3437, k=7: 2.949 for 2.9483), hence the tolerance.
    assert stats.nemenyi_q(k, 0.05) == pytest.approx(q05, abs=1e-3)
    assert stats.nemenyi_q(k, 0.10) == pytest.approx(q10, abs=1e-3)


def test_critical_difference():
    # Demšar's example: k = 4 classifiers, N = 14 data sets, CD = 1.25.
    assert stats.critical_difference(4, 14) == pytest.approx(1.25, abs=5e-3)
    assert stats.critical_difference(5, 40) == pytest.approx(2.728 * math.sqrt(30 / 240), abs=1e-3)


def test_holm_by_hand():
    adj = stats.holm([0.01, 0.04, 0.03, 0.005])
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 -> monotone 0.06
    np.testing.assert_allclose(adj, [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(stats.holm([0.5, 0.9]), [1.0, 1.0])  # 0.5*2 caps at 1; monotone
    np.testing.assert_allclose(stats.holm([0.2, 0.01]), [0.2, 0.02])
    assert np.isnan(stats.holm([np.nan, 0.01])[0]) and stats.holm([np.nan, 0.01])[1] == pytest.approx(0.01)


def test_nemenyi_groups():
    assert stats.nemenyi_groups([1.0, 1.5, 3.0, 3.4, 5.0], 1.0) == [[0, 1], [2, 3]]
    assert stats.nemenyi_groups([2.6, 1.0, 1.8], 1.0) == [[1, 2], [2, 0]]  # overlapping groups, rank order
    assert stats.nemenyi_groups([1.0, 2.0, 3.0], 5.0) == [[0, 1, 2]]
    assert stats.nemenyi_groups([1.0, 3.0], 1.0) == []


def test_compare_full_and_pairwise_against_scipy():
    rng = np.random.default_rng(1)
    data = rng.normal(0, 1, (40, 4)) + np.array([0.0, 0.2, 1.0, 1.5])
    c = stats.compare(data, ["a", "b", "c", "d"], measure="best", alpha=0.05)
    assert c.n_blocks == 40 and c.friedman.pvalue < 0.05
    np.testing.assert_allclose(c.average_ranks, stats.average_ranks(data))
    assert c.cd == pytest.approx(stats.critical_difference(4, 40))
    assert len(c.pairs) == 6
    ab = c.pairs[0]
    ref = sps.wilcoxon(data[:, 0], data[:, 1])
    assert (ab.a, ab.b) == ("a", "b") and ab.wilcoxon_pvalue == pytest.approx(ref.pvalue)
    np.testing.assert_allclose([p.holm_pvalue for p in c.pairs], stats.holm([p.wilcoxon_pvalue for p in c.pairs]))
    assert next(p for p in c.pairs if (p.a, p.b) == ("a", "d")).significant
    d = json.loads(json.dumps(c.to_dict(), allow_nan=False))
    assert d["labels"] == ["a", "b", "c", "d"] and d["friedman"]["df"] == 3
    assert "Friedman" in c.to_markdown()


def test_degenerate_inputs():
    one = stats.compare(np.ones((5, 1)), ["only"])
    assert one.friedman is None and one.pairs == [] and any("fewer than two" in n for n in one.notes)
    two = stats.compare(np.array([[1.0, 2.0], [2.0, 3.0], [0.0, 5.0], [1.0, 1.5]]), ["x", "y"])
    assert two.friedman is None and len(two.pairs) == 1 and any("three" in n for n in two.notes)
    flat = stats.compare(np.full((6, 3), 7.0), ["a", "b", "c"])
    assert flat.friedman.pvalue == 1.0 and math.isnan(flat.friedman.statistic)
    assert all(p.wilcoxon_pvalue == 1.0 and not p.significant for p in flat.pairs)
    assert flat.groups == [["a", "b", "c"]] and any("tie" in n for n in flat.notes)
    json.dumps(flat.to_dict(), allow_nan=False)  # NaN became null
    holes = np.arange(12.0).reshape(4, 3)
    holes[1, 2] = np.nan
    h = stats.compare(holes, ["a", "b", "c"])
    assert h.n_blocks == 3 and any("NaN" in n for n in h.notes)
    assert stats.compare(np.ones((1, 3)), ["a", "b", "c"]).friedman is None


def _synthetic(V=3, R=2, N=5, G=8, seed=0, flat=False):
    rng = np.random.default_rng(seed)
    skill = np.linspace(0.3, 1.0, V)[:, None, None, None]
    g = np.arange(G)
    maxima = np.array([72.0, 76.0, 40.0])[:R]
    curve = 1 - np.exp(-(g + 1) / 3)
    best = np.round(skill * maxima[None, :, None, None] * curve + rng.normal(0, 4, (V, R, N, G)))
    best = np.minimum(np.maximum.accumulate(best, axis=-1), maxima[None, :, None, None])
    mean = best - 3000 * rng.random((V, R, N, G))
    if flat:
        best = np.full((V, R, N, G), 10.0)
        mean = np.full((V, R, N, G), -5.0)
    return SweepResult.from_history(
        [f"v{i}" for i in range(V)],
        ["env1", "env2", "env3"][:R],
        best,
        mean,
        maxima,
        meta={"wall_time_s": 1.0, "name": "synthetic"},
    )


def test_report_writes_every_file(tmp_path):
    res = _synthetic()
    res.save(tmp_path)
    calls = []

    def trajectories(result, directory):
        calls.append(result.variants)
        p = directory / "trajectory_env1.png"
        p.write_bytes(b"\x89PNG\r\n\x1a\n")
        return [p]

    written = {p.name for p in report(tmp_path, extra=[trajectories])}
    expected = {
        "success.md",
        "success.csv",
        "fitness_best.png",
        "fitness_mean.png",
        "stats.md",
        "stats.json",
        "cd_best.png",
        "cd_mean.png",
        "report.md",
        "trajectory_env1.png",
    }
    assert written == expected and calls == [res.variants]
    for name in expected:
        assert (tmp_path / name).stat().st_size > 0, name
    for name in ("fitness_best.png", "fitness_mean.png", "cd_best.png", "cd_mean.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    payload = json.loads((tmp_path / "stats.json").read_text())
    assert set(payload["comparisons"]) == {"best", "mean"}
    best = payload["comparisons"]["best"]
    assert best["n_blocks"] == 2 * 5 and best["labels"] == res.variants
    table, _ = stats.blocks(res, "best")
    assert best["friedman"]["pvalue"] == pytest.approx(sps.friedmanchisquare(*table.T).pvalue)
    index = (tmp_path / "report.md").read_text()
    assert "trajectory_env1.png" in index and "| room | v0 | v1 | v2 |" in index
    assert (tmp_path / "success.csv").read_text().splitlines()[0] == "room,v0,v1,v2"


def test_report_band_iqr_and_one_room(tmp_path):
    res = _synthetic(V=2, R=1, N=3, G=4)
    res.save(tmp_path)
    names = {p.name for p in report(tmp_path, band="iqr")}
    assert {"fitness_best.png", "cd_best.png", "stats.md"} <= names
    assert "three variants" in (tmp_path / "stats.md").read_text()


def test_report_degenerate_inputs(tmp_path):
    single = tmp_path / "single"
    _synthetic(V=1).save(single)
    names = {p.name for p in report(single)}
    assert "cd_best.png" not in names and "fitness_best.png" in names
    assert "fewer than two variants" in (single / "stats.md").read_text()
    flat = tmp_path / "flat"
    _synthetic(flat=True).save(flat)
    report(flat)
    cmp = json.loads((flat / "stats.json").read_text())["comparisons"]["best"]
    assert cmp["friedman"]["pvalue"] == 1.0 and cmp["friedman"]["statistic"] is None
    one_run = tmp_path / "one_run"
    _synthetic(N=1, R=1).save(one_run)
    report(one_run)  # a single block: no test, no crash
    assert "fewer than two blocks" in (one_run / "stats.md").read_text()


def test_blocks_layout():
    res = _synthetic(V=2, R=2, N=3, G=4)
    table, labels = stats.blocks(res, "best")
    assert table.shape == (6, 2) and labels[0] == ("env1", 0) and labels[3] == ("env2", 0)
    np.testing.assert_array_equal(table[4], res.best_fitness[:, 1, 1, -1])
    mean_table, _ = stats.blocks(res, "mean")
    np.testing.assert_allclose(mean_table[0], res.mean_fitness[:, 0, 0].mean(axis=-1))
    with pytest.raises(ValueError):
        stats.blocks(res, "median")
