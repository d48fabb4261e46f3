"""Whether a report's ordering is resolved: a bootstrap interval per variant and a test against a
reference variant.

* :func:`bootstrap_interval` -- the percentile interval of the mean over seeds (10,000 resamples
  of the seeds with replacement, a fixed generator: the same values give the same interval).
* :func:`welch_test` -- Welch's two-sided t-test of two variants' seed values (unequal
  variances), the difference of their means and its p-value.
* :func:`comparison_rows` -- one row per variant against the reference, for the report.
* :func:`paired_by_trunk` / :func:`trunk_comparison_rows` -- for sweeps whose children of a seed
  start from one upstream checkpoint (an NN trunk: ``checkpoints``, ``restarts``), so that they
  are paired and a seed's restarts not independent: the difference to the reference per trunk
  (each side's mean over that trunk's restarts) and a paired t-test over the trunks, the unit
  that was sampled independently.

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


def rows_against_reference(metrics: list[str], rows: list, reference: str, cell) -> list[list[str]]:
    """``[variant, cell(row, reference row, metric) per metric]`` for every variant but the
    reference; a reference without a finished run is refused, naming the variants."""
    by_name = {r.variant: r for r in rows}
    if reference not in by_name:
        raise ValueError(
            f"reference variant {reference!r} has no finished run; variants: {sorted(by_name)}"
        )
    base = by_name[reference]
    return [
        [row.variant, *(cell(row, base, metric) for metric in metrics)]
        for row in rows
        if row.variant != reference
    ]


def p_text(p: float) -> str:
    """A p-value as the tables print it: three decimals, ``n/a`` for nan."""
    return "n/a" if math.isnan(p) else f"{p:.3f}"


def comparison_rows(metrics: list[str], rows: list, reference: str) -> list[list[str]]:
    """``[variant, 'diff (p = ...)' per metric]`` for every variant but the reference."""

    def cell(row, base, metric: str) -> str:
        difference, p = welch_test(row.values.get(metric, []), base.values.get(metric, []))
        return "n/a" if math.isnan(difference) else f"{difference:+.3f} (p = {p_text(p)})"

    return rows_against_reference(metrics, rows, reference, cell)


def trunk_of(seed_label: str) -> str:
    """The upstream seed (trunk) of a child's seed label: ``"1r2"`` (restart 2 of seed 1) -> ``"1"``."""
    return seed_label.split("r")[0]


def paired_by_trunk(
    values: dict[str, float], reference: dict[str, float]
) -> tuple[float, float, dict[str, float]]:
    """Seed label -> value for a variant and for the reference: (mean over trunks of the
    difference, two-sided p of the paired t-test over trunks, trunk -> difference). Each side is
    first averaged over the restarts of a trunk; only trunks present on both sides count. p is
    nan below two trunks, 1 / 0 when the difference is the same on every trunk (0 / not 0)."""
    from scipy import stats

    def by_trunk(by_seed: dict[str, float]) -> dict[str, float]:
        return {t: float(np.mean(v)) for t, v in restarts_by_trunk(by_seed).items()}

    mine, theirs = by_trunk(values), by_trunk(reference)
    differences = {t: mine[t] - theirs[t] for t in sorted(mine.keys() & theirs.keys())}
    if not differences:
        return math.nan, math.nan, {}
    d = np.asarray(list(differences.values()))
    if len(d) < 2:
        return float(d.mean()), math.nan, differences
    if d.var(ddof=1) == 0:
        return float(d.mean()), 1.0 if d.mean() == 0 else 0.0, differences
    return float(d.mean()), float(stats.ttest_1samp(d, 0.0).pvalue), differences


def restarts_by_trunk(by_seed: dict[str, float]) -> dict[str, list[float]]:
    """Seed label -> value, grouped by trunk (:func:`trunk_of`); nan values are left out."""
    groups: dict[str, list[float]] = {}
    for label, value in by_seed.items():
        if not math.isnan(value):
            groups.setdefault(trunk_of(label), []).append(value)
    return groups


def within_trunks(values: dict[str, float], reference: dict[str, float]) -> tuple[float, float]:
    """Seed label -> value for a variant and for the reference: (mean over trunks of the
    difference of the restart means, two-sided p of its t-test with the trunks held fixed).

    The error is the restarts' spread inside each (variant, trunk) cell, pooled over the cells
    (sum of n - 1 degrees of freedom): a randomised block design with the trunk as the block. It
    says whether the ordering is resolved on these trunks; :func:`paired_by_trunk`, whose error
    is how much the difference varies between trunks, says whether it carries over to new ones.
    Only trunks present on both sides count; p is nan without a cell of two restarts, and
    1 / 0 when no cell varies (difference 0 / not 0).
    """
    from scipy import stats

    mine, theirs = restarts_by_trunk(values), restarts_by_trunk(reference)
    trunks = sorted(mine.keys() & theirs.keys())
    if not trunks:
        return math.nan, math.nan
    cells = [mine[t] for t in trunks] + [theirs[t] for t in trunks]
    difference = float(np.mean([np.mean(mine[t]) - np.mean(theirs[t]) for t in trunks]))
    dof = sum(len(c) - 1 for c in cells)
    if dof == 0:
        return difference, math.nan
    pooled = sum(float(np.sum((np.asarray(c) - np.mean(c)) ** 2)) for c in cells) / dof
    if pooled == 0:
        return difference, 1.0 if difference == 0 else 0.0
    scale = math.sqrt(pooled * sum(1 / len(mine[t]) + 1 / len(theirs[t]) for t in trunks))
    t_value = difference / (scale / len(trunks))
    return difference, float(2 * stats.t.sf(abs(t_value), dof))


def trunk_comparison_rows(metrics: list[str], rows: list, reference: str) -> list[list[str]]:
    """``[variant, 'diff (p = ..., within p = ...; trunk: diff, ...)' per metric]`` for every
    variant but the reference, from each row's ``by_seed`` values: p over the trunks
    (:func:`paired_by_trunk`) and with the trunks held fixed (:func:`within_trunks`)."""

    def cell(row, base, metric: str) -> str:
        mine = {s: v[metric] for s, v in row.by_seed.items() if metric in v}
        theirs = {s: v[metric] for s, v in base.by_seed.items() if metric in v}
        difference, p, per_trunk = paired_by_trunk(mine, theirs)
        if math.isnan(difference):
            return "n/a"
        trunks = ", ".join(f"{t}: {d:+.3f}" for t, d in per_trunk.items())
        _, p_within = within_trunks(mine, theirs)
        return f"{difference:+.3f} (p = {p_text(p)}, within p = {p_text(p_within)}; {trunks})"

    return rows_against_reference(metrics, rows, reference, cell)
