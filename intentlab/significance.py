"""Whether a report's ordering is resolved: a bootstrap interval per variant and a test against a
reference variant.

* :func:`bootstrap_interval` -- the percentile interval of the mean over seeds (10,000 resamples
  of the seeds with replacement, a fixed generator: the same values give the same interval).
* :func:`welch_test` -- Welch's two-sided t-test of two variants' seed values (unequal
  variances), the difference of their means and its p-value.
* :func:`comparison_rows` -- one row per variant against the reference, for the report.

With 3-5 seeds these are coarse: a p-value above 0.05 says the seeds do not order the two
variants, not that they are equal.
"""

from __future__ import annotations

import math

import numpy as np


def bootstrap_interval(
    values: list[float], level: float = 0.95, resamples: int = 10000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean; (nan, nan) for fewer than two values."""
    data = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if len(data) < 2:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, len(data), size=(resamples, len(data)))].mean(axis=1)
    tail = (1 - level) / 2
    return float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail))


def welch_test(values: list[float], reference: list[float]) -> tuple[float, float]:
    """(mean(values) - mean(reference), two-sided p of Welch's t-test); p is nan below two values
    on either side, 1 when both sides are constant and equal, 0 when constant and different."""
    from scipy import stats

    a = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    b = np.asarray([v for v in reference if not math.isnan(v)], dtype=float)
    if len(a) == 0 or len(b) == 0:
        return math.nan, math.nan
    difference = float(a.mean() - b.mean())
    if len(a) < 2 or len(b) < 2:
        return difference, math.nan
    if a.var(ddof=1) == 0 and b.var(ddof=1) == 0:
        return difference, 1.0 if difference == 0 else 0.0
    return difference, float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def comparison_rows(metrics: list[str], rows: list, reference: str) -> list[list[str]]:
    """``[variant, 'diff (p = ...)' per metric]`` for every variant but the reference."""
    by_name = {r.variant: r for r in rows}
    if reference not in by_name:
        raise ValueError(
            f"reference variant {reference!r} has no finished run; variants: {sorted(by_name)}"
        )
    base = by_name[reference]
    out = []
    for row in rows:
        if row.variant == reference:
            continue
        cells = [row.variant]
        for metric in metrics:
            difference, p = welch_test(row.values.get(metric, []), base.values.get(metric, []))
            cells.append(
                "n/a"
                if math.isnan(difference)
                else f"{difference:+.3f} (p = {'n/a' if math.isnan(p) else f'{p:.3f}'})"
            )
        out.append(cells)
    return out
