"""Success proportions: Wilson intervals against the published values of
Newcombe (1998) and the interval's defining quadratic, Fisher's exact test
against a hypergeometric enumeration and Fisher's own tea-tasting table,
Holm's adjustment across a family, and the fidelity study's table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gepjax.errors import UserError
from gepjax.experiments import proportions as pr


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        # Newcombe, "Two-sided confidence intervals for the single proportion"
        # (1998), Table I, method 3 (the Wilson score interval)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0000, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_matches_newcombe(k, n, low, high):
    lo, hi = pr.wilson(k, n)
    assert (round(lo, 4), round(hi, 4)) == (low, high)


@pytest.mark.parametrize("k, n", [(10, 20), (9, 20), (4, 20), (7, 20), (20, 20), (3, 7)])
def test_wilson_bounds_solve_the_score_equation(k, n):
    # p with (k/n - p)^2 = z^2 p (1 - p) / n: the two roots of a quadratic
    z = 1.959963984540054
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    roots = np.sort(np.roots([a, b, c]).real)
    np.testing.assert_allclose(pr.wilson(k, n), np.clip(roots, 0, 1), atol=1e-12)


def _fisher_by_enumeration(a, b, c, d):
    r1, c1, n = a + b, a + c, a + b + c + d

    def prob(x):
        return math.comb(c1, x) * math.comb(n - c1, r1 - x) / math.comb(n, r1)

    p0 = prob(a)
    lo, hi = max(0, c1 - (c + d)), min(c1, r1)
    return sum(prob(x) for x in range(lo, hi + 1) if prob(x) <= p0 * (1 + 1e-7))


def test_fisher_exact():
    # Fisher's lady tasting tea: 3 of 4 cups right, two-sided p = 34/70
    assert pr.fisher_exact(3, 4, 1, 4) == pytest.approx(34 / 70)
    for k1, k2 in [(10, 10), (10, 9), (4, 7), (0, 10), (20, 4), (13, 5)]:
        assert pr.fisher_exact(k1, 20, k2, 20) == pytest.approx(_fisher_by_enumeration(k1, 20 - k1, k2, 20 - k2))
    assert pr.fisher_exact(10, 20, 10, 20) == pytest.approx(1.0)


def test_compare_holm_adjusts_the_family():
    rows = [("a", 10, 20, 10, 20), ("b", 0, 20, 10, 20), ("c", 2, 20, 9, 20), ("d", 20, 20, 4, 20)]
    got = pr.compare(rows)
    p = np.array([_fisher_by_enumeration(k, n - k, rk, rn - rk) for _, k, n, rk, rn in rows])
    order = np.argsort(p)
    holm = np.empty(4)
    running = 0.0
    for i, j in enumerate(order):  # Holm (1979), step down
        running = max(running, min(1.0, (4 - i) * p[j]))
        holm[j] = running
    np.testing.assert_allclose([c.p for c in got], p, rtol=1e-9)
    np.testing.assert_allclose([c.p_holm for c in got], holm, rtol=1e-9)
    assert got[0].rate == 0.5 and got[3].ref_rate == 0.2
    assert (got[1].low, round(got[1].high, 4)) == (0.0, 0.1611)


@pytest.mark.parametrize("k, n", [(21, 20), (-1, 20), (1, 0), (1.5, 3)])
def test_bad_counts_are_user_errors(k, n):
    with pytest.raises(UserError) as e:
        pr.wilson(k, n)
    assert "\n" not in str(e.value)


def test_fidelity_report_table(tmp_path):
    """The fidelity table of a synthetic results folder: our successes,
    Wilson intervals and Holm-adjusted Fisher tests against Table IV."""
    from gepjax.experiments.config import apply_overrides, expand_variants, load_config
    from gepjax.experiments.results import SweepResult
    from gepjax.problems.wallfollow import paper, studies

    cfg = apply_overrides(load_config("configs/fidelity.toml"), ["runs=20", "generations=2"])
    labels = [v.label for v in expand_variants(cfg)]
    V, R, K = len(labels), 2, 20
    best = np.zeros((V, R, K, 2))
    wins = {}
    rng = np.random.default_rng(0)
    for v in range(V):
        for r, top in enumerate((72.0, 76.0)):
            k = int(rng.integers(0, 21))
            wins[(labels[v], r)] = k
            best[v, r, :k, 1] = top
    res = SweepResult.from_history(labels, ["env1", "env2"], best, best, [72.0, 76.0], config_toml=cfg.to_toml())
    res.save(tmp_path / "res")
    paths = studies.fidelity_report(tmp_path / "res", tmp_path / "doc")
    text = (tmp_path / "doc" / "fidelity.md").read_text()
    rows, _, variants, _ = studies.fidelity_rows(tmp_path / "res")
    assert len(rows) == V * R
    family = [(f"{s} {a} {room}", k, n, pk, 20) for s, a, room, k, n, pk in rows]
    comps = pr.compare(family)
    for (s, a, room, k, n, pk), c in zip(rows, comps):
        assert (
            k
            == wins[
                (
                    next(lab for lab in labels if variants[lab].activation == a and lab.startswith(s)),
                    ["env1", "env2"].index(room),
                )
            ]
        )
        assert pk == paper.PAPER_SUCCESSES[(a, room)]
        assert f"| {s} | {a} | {room} | {k}/{n} ({100 * k / n:.0f} %) |" in text
        assert pr.format_p(c.p_holm) in text
    assert "fidelity.csv" in [p.name for p in paths]
    # the same study through the command line (gepjax study fidelity DIR --out DIR)
    from gepjax.experiments import cli

    assert cli.main(["study", "fidelity", str(tmp_path / "res"), "--out", str(tmp_path / "cli")]) == 0
    for name in ("fidelity.md", "fidelity.csv"):
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "doc" / name).read_bytes()
