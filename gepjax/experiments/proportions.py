"""Success proportions: Wilson score intervals and two-sided Fisher exact
tests against reference counts, Holm-corrected across a family.

Success rates of 20 runs (Table IV of the paper) are binomial proportions
with wide uncertainty: 10/20 has a 95 % Wilson interval of about 30-70 %.
A reproduction is compared with the paper's counts by Fisher's exact test
on the 2 x 2 table (successes and failures of ours and of the paper's runs),
two-sided, and the p-values of every comparison of a study are adjusted
together by Holm's step-down method
(:func:`gepjax.experiments.stats.holm`).

References: Wilson, "Probable inference, the law of succession, and
statistical inference" (1927); Newcombe, "Two-sided confidence intervals
for the single proportion" (1998); Fisher's exact test as
``scipy.stats.fisher_exact``; Holm, "A simple sequentially rejective
multiple test procedure" (1979).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as _sps

from gepjax.errors import UserError
from gepjax.experiments.stats import format_p, holm  # noqa: F401  (format_p: for tables of comparisons)


def _counts(k, n, what: str = "") -> tuple[int, int]:
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise UserError("successes", f"{what}successes and runs must be whole numbers, got {k!r} of {n!r}")
    k, n = int(k), int(n)
    if n < 1 or not 0 <= k <= n:
        raise UserError("successes", f"{what}need 0 <= successes <= runs and runs >= 1, got {k} of {n}")
    return k, n


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``k / n``.

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``z``
    the two-sided normal quantile of ``confidence`` (1.95996 at 95 %);
    Newcombe (1998), method 3.  Unlike the normal (Wald) interval it stays
    inside [0, 1] and is not empty at 0 or n successes.

    Args:
        k: successes.
        n: trials (runs).
        confidence: the coverage, in (0, 1).

    Returns:
        ``(low, high)`` as fractions.

    Examples:
        >>> [round(x, 4) for x in wilson(10, 20)]
        [0.2993, 0.7007]
        >>> [round(x, 4) for x in wilson(0, 20)]
        [0.0, 0.1611]
    """
    k, n = _counts(k, n)
    if not 0.0 < confidence < 1.0:
        raise UserError("confidence", f"must lie in (0, 1), got {confidence!r}")
    z = float(_sps.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def fisher_exact(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided Fisher exact test of ``k1 / n1`` against ``k2 / n2``: the
    p-value of the 2 x 2 table ``[[k1, n1 - k1], [k2, n2 - k2]]``
    (``scipy.stats.fisher_exact``: the total probability, under the
    hypergeometric law with the table's margins, of the tables no more
    likely than the observed one).

    Examples:
        >>> round(fisher_exact(10, 20, 10, 20), 6)
        1.0
        >>> round(fisher_exact(0, 20, 10, 20), 6)
        0.000436
    """
    k1, n1 = _counts(k1, n1)
    k2, n2 = _counts(k2, n2)
    return float(_sps.fisher_exact([[k1, n1 - k1], [k2, n2 - k2]], alternative="two-sided").pvalue)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One proportion beside its reference.

    Attributes:
        label: what is compared (e.g. ``"simbad-3hz ramp env1"``).
        successes, runs: ours.
        ref_successes, ref_runs: the reference's (the paper's).
        low, high: our Wilson interval (fractions).
        p: the two-sided Fisher exact p-value.
        p_holm: ``p`` adjusted by Holm's method across the family.
    """

    label: str
    successes: int
    runs: int
    ref_successes: int
    ref_runs: int
    low: float
    high: float
    p: float
    p_holm: float

    @property
    def rate(self) -> float:
        return self.successes / self.runs

    @property
    def ref_rate(self) -> float:
        return self.ref_successes / self.ref_runs


def compare(rows: Sequence[tuple[str, int, int, int, int]], confidence: float = 0.95) -> list[Comparison]:
    """Every ``(label, successes, runs, ref_successes, ref_runs)`` row with
    its Wilson interval and its Fisher exact p-value, the p-values
    Holm-adjusted together (one family).

    Examples:
        >>> c = compare([("a", 10, 20, 10, 20), ("b", 0, 20, 10, 20)])
        >>> [round(x.p_holm, 6) for x in c]
        [1.0, 0.000872]
    """
    rows = list(rows)
    ps = [fisher_exact(k, n, rk, rn) for _, k, n, rk, rn in rows]
    adjusted = holm(ps) if rows else np.zeros(0)
    out = []
    for (label, k, n, rk, rn), p, ph in zip(rows, ps, adjusted):
        lo, hi = wilson(k, n, confidence)
        out.append(Comparison(str(label), int(k), int(n), int(rk), int(rn), lo, hi, p, float(ph)))
    return out


__all__ = ["Comparison", "compare", "fisher_exact", "format_p", "wilson"]
