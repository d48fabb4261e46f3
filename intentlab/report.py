"""``intentlab report SWEEP``: the paper-style table of a sweep, read back from MLflow.

Rows are variants, columns the sweep file's metrics as ``mean ± std`` over seeds (sample std; a
variant with one seed shows its value alone, since one run has no spread) and, from three seeds on,
the 95 % bootstrap interval of the mean in brackets, plus the number of seeds and the mean wall
time of a child (its training time over every attempt, resumes included, where the run logged
``train_time_s``; a lower bound, ``>= N s``, for one resumed from a checkpoint older than that
clock; else the runner's wall time of its last attempt). With a reference variant (the
sweep file's ``reference``, or ``--reference``) a second table gives every other variant's
difference to it and the p-value of Welch's t-test (:mod:`intentlab.significance`), so the report
says whether its ordering is resolved; a sweep whose variants start from an upstream child's
checkpoint (``checkpoints``, ``restarts``) adds the same comparison per upstream seed (trunk) with
a paired t-test over the trunks, since the children of one trunk are paired and its restarts not
independent, and a test with the trunks held fixed (the restarts' spread inside a trunk as the
error). The tables are printed, written as Markdown and CSV with a bar plot (every run a dot on its
variant's bar, coloured by its upstream seed) to ``reports/<sweep>/`` and logged to the parent run.
With ``--retests`` a metric added after a child ran comes from a later ``intentlab test`` of its
checkpoint (a run tagged ``tested_from_run_id``), the cell marked and the run named.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from intentlab.metric_names import current_metric_name
from intentlab.sweep import (
    PARENT_TAG,
    SEED_TAG,
    TRAIN_TIME_PARTIAL_TAG,
    TRAIN_TIME_TAG,
    VARIANT_TAG,
    WALL_TAG,
    Sweep,
)
from intentlab.sweep_reuse import REUSED_TAG
from intentlab.tracking_store import TESTED_FROM_TAG, is_retest

RETEST_MARK = "†"


@dataclass
class Retest:
    """Metrics a child's own test did not log, filled from a later test of its checkpoint."""

    run_id: str
    metrics: list[str]
    differences: list[str]  # "key child -> retest" for the model and data settings that differ
    checkpoint: str  # the file it tested


@dataclass
class Row:
    variant: str
    values: dict[str, list[float]]
    seeds: list[str]
    wall_s: list[float]
    by_seed: dict[str, dict[str, float]] = field(default_factory=dict)  # seed label -> metrics
    retests: dict[str, Retest] = field(default_factory=dict)  # seed label -> what it filled
    wall_lower_bound: bool = False  # a run's training time is known only in part


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and sample standard deviation; the std is NaN for fewer than two values."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else math.nan
    return mean, std


def metric_cell(values: list[float]) -> str:
    """``mean ± std [bootstrap interval]`` (the interval from three values on), the mean alone for
    one value, ``n/a`` for none."""
    from intentlab.significance import bootstrap_interval

    mean, std = mean_std(values)
    if math.isnan(mean):
        return "n/a"
    if math.isnan(std):
        return f"{mean:.3f}"
    if len(values) < 3:
        return f"{mean:.3f} ± {std:.3f}"
    low, high = bootstrap_interval(values)
    return f"{mean:.3f} ± {std:.3f} [{low:.3f}, {high:.3f}]"


def newest_per_variant_and_seed(children: list) -> list:
    """The FINISHED child runs, one per (variant, seed): the newest where the store holds several
    (two runners at once, a rerun by hand), with a note, so n and the spread count each seed once.
    A later test of a child's checkpoint (tag ``tested_from_run_id``) is not a child, even when it
    was run from the child's logged config and so carries its parent and tags."""
    chosen: dict[tuple[str, str], object] = {}
    repeats: dict[tuple[str, str], int] = {}
    for child in children:
        if child.info.status != "FINISHED" or is_retest(child):
            continue
        key = (
            child.data.tags.get(VARIANT_TAG, child.info.run_name),
            child.data.tags.get(SEED_TAG, "?"),
        )
        repeats[key] = repeats.get(key, 0) + 1
        if key not in chosen or (child.info.end_time or 0) > (chosen[key].info.end_time or 0):
            chosen[key] = child
    for (variant, seed), count in repeats.items():
        if count > 1:
            print(
                f"note: {count} finished runs of {variant} seed {seed} under this parent; the newest is counted"
            )
    order = {id(c): i for i, c in enumerate(children)}
    return sorted(chosen.values(), key=lambda c: order[id(c)])


def tested_runs(client, child) -> list:
    """The child and, for one adopted from another sweep (tag ``reused_from``), the runs it was
    copied from, nearest first: its checkpoint still holds the first run's id, so a later test of
    it is tagged with that id."""
    runs, seen = [child], {child.info.run_id}
    source = child.data.tags.get(REUSED_TAG)
    while source and source not in seen:
        seen.add(source)
        try:
            run = client.get_run(source)
        except Exception:  # the source was deleted from the store
            break
        runs.append(run)
        source = run.data.tags.get(REUSED_TAG)
    return runs


def newest_retest(client, child, experiment_ids: list[str]):
    """The newest FINISHED run, in any of the experiments, that tested the child's checkpoint
    after the child (or the run it was copied from) had finished: tagged ``tested_from_run_id``
    with that run's id by ``intentlab test --ckpt_path`` with other evaluation options (cli.py).
    A test started while the run still trained tested an earlier state and is passed over. None
    if there is none."""
    newest = None
    for tested in tested_runs(client, child):
        for run in client.search_runs(
            experiment_ids, f"tags.{TESTED_FROM_TAG} = '{tested.info.run_id}'", max_results=1000
        ):
            if run.info.status != "FINISHED":
                continue
            if (run.info.start_time or 0) < (tested.info.end_time or math.inf):
                continue
            if newest is None or (run.info.end_time or 0) > (newest.info.end_time or 0):
                newest = run
    return newest


def evaluation_differences(child, retest) -> list[str]:
    """The model, data and seed settings (logged parameters) in which ``retest`` differs from the
    run whose checkpoint it tested, as ``key child -> retest``: what could make a filled-in number
    other than what the child's own test would have logged."""
    a, b = child.data.params, retest.data.params
    keys = sorted(
        k for k in set(a) | set(b) if k.startswith(("model.", "data.")) or k == "seed_everything"
    )
    return [f"{k} {a.get(k)} -> {b.get(k)}" for k in keys if a.get(k) != b.get(k)]


def retest_notes(metrics: list[str], rows: list[Row]) -> str:
    """The Markdown paragraph naming, per marked cell's run, the retest run, the metrics it filled
    and the settings it changed; an empty string when no shown metric was filled."""
    lines = []
    for row in rows:
        for seed, retest in row.retests.items():
            shown = [m for m in retest.metrics if m in metrics]
            if shown:
                changed = "; ".join(retest.differences) or "none"
                lines.append(
                    f"- {row.variant} seed {seed}: {', '.join(shown)} from run {retest.run_id}, "
                    f"a test of {retest.checkpoint} (model and data settings changed: {changed})"
                )
    if not lines:
        return ""
    return (
        f"\n\n{RETEST_MARK}: the cell includes values that a later `intentlab test` of a child's "
        "checkpoint logged (`--retests`), for metrics the child's own test did not log:\n\n"
        + "\n".join(lines)
    )


def logged_sweep(client, parent) -> Sweep | None:
    """The sweep file logged to the parent run, or None (none logged, or unreadable)."""
    try:
        sweep_files = [
            a.path for a in client.list_artifacts(parent.info.run_id) if a.path.endswith(".yaml")
        ]
        if sweep_files:
            local = client.download_artifacts(parent.info.run_id, sweep_files[0])
            return Sweep.load(local, check_configs=False)
    except Exception:
        return None
    return None


def collect(sweep_name: str, metrics: list[str] | None = None, retests: bool = False):
    """The latest parent run of the sweep, its metric list and one Row per variant (FINISHED
    children). With ``retests``, a metric a child did not log is taken from the newest finished
    run that tested the child's checkpoint later (:func:`newest_retest`), if that run logged it;
    the child's own numbers are never replaced."""
    from mlflow import MlflowClient

    from intentlab.tracking_store import active_tracking_uri, ensure_store

    ensure_store(active_tracking_uri())
    client = MlflowClient(active_tracking_uri())
    exp = client.get_experiment_by_name(sweep_name)
    if exp is None:
        raise SystemExit(
            f"no MLflow experiment named {sweep_name!r} in {active_tracking_uri()}; run the sweep first"
        )
    parents = client.search_runs(
        [exp.experiment_id], f"tags.{PARENT_TAG} = '{sweep_name}'", order_by=["start_time DESC"]
    )
    if not parents:
        raise SystemExit(f"experiment {sweep_name!r} has no sweep parent run")
    parent = parents[0]
    if metrics is None:
        # the sweep file logged to the parent run names the metrics
        logged = logged_sweep(client, parent)
        metrics = logged.metrics if logged is not None else None
    children = client.search_runs(
        [exp.experiment_id],
        f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'",
        order_by=["start_time ASC"],
        max_results=10000,
    )
    everywhere = (
        [e.experiment_id for e in client.search_experiments(max_results=50000)] if retests else []
    )
    rows: dict[str, Row] = {}
    for child in newest_per_variant_and_seed(children):
        variant = child.data.tags.get(VARIANT_TAG, child.info.run_name)
        row = rows.setdefault(variant, Row(variant, {}, [], []))
        row.seeds.append(child.data.tags.get(SEED_TAG, "?"))
        if TRAIN_TIME_TAG in child.data.tags:  # training over every attempt, resumes included
            row.wall_s.append(float(child.data.tags[TRAIN_TIME_TAG]))
        elif TRAIN_TIME_PARTIAL_TAG in child.data.tags:  # resumed from a checkpoint without a clock
            seen = [float(child.data.tags[TRAIN_TIME_PARTIAL_TAG])]
            seen += [float(child.data.tags[WALL_TAG])] if WALL_TAG in child.data.tags else []
            row.wall_s.append(max(seen))
            row.wall_lower_bound = True
        elif WALL_TAG in child.data.tags:  # the runner's last attempt, test included
            row.wall_s.append(float(child.data.tags[WALL_TAG]))
        elif child.info.end_time and child.info.start_time:
            row.wall_s.append((child.info.end_time - child.info.start_time) / 1000)
        logged = {current_metric_name(k): v for k, v in child.data.metrics.items()}
        retest = newest_retest(client, child, everywhere) if retests else None
        if retest is not None:
            retested = {current_metric_name(k): v for k, v in retest.data.metrics.items()}
            added = {name: value for name, value in retested.items() if name not in logged}
            if added:
                logged.update(added)
                row.retests[row.seeds[-1]] = Retest(
                    retest.info.run_id,
                    sorted(added),
                    evaluation_differences(child, retest),
                    retest.data.params.get("ckpt_path", "?"),
                )
        row.by_seed[row.seeds[-1]] = logged
        for key, value in sorted(logged.items()):  # all of them: the report names what it lacks
            row.values.setdefault(key, []).append(value)
    if metrics is None:
        metrics = sorted({k for r in rows.values() for k in r.values if k.startswith("test/")})
    return client, parent, metrics, list(rows.values())


def unlogged_metrics(metrics: list[str], rows: list[Row]) -> list[str]:
    """The report's metrics that no finished run logged (a typo in the sweep file, a renamed
    metric): their column would be n/a throughout."""
    return [m for m in metrics if rows and not any(row.values.get(m) for row in rows)]


def warn_unlogged(metrics: list[str], rows: list[Row]) -> None:
    missing = unlogged_metrics(metrics, rows)
    if missing:
        logged = sorted({k for row in rows for k in row.values} - set(metrics))
        print(
            f"warning: no run logged {', '.join(missing)}; their columns are n/a. Check the sweep "
            f"file's metrics (the children logged {', '.join(logged) or 'nothing else asked for'})",
            file=sys.stderr,
        )


def table(metrics: list[str], rows: list[Row]) -> tuple[str, list[list[str]]]:
    header = ["variant", *metrics, "seeds", "wall time / run"]
    body = []
    for row in rows:
        cells = [row.variant]
        cells += [
            metric_cell(row.values.get(m, []))
            + (f" {RETEST_MARK}" if any(m in r.metrics for r in row.retests.values()) else "")
            for m in metrics
        ]
        wall = mean_std(row.wall_s)[0]
        cells += [
            f"{len(row.seeds)} ({','.join(row.seeds)})",
            "n/a" if math.isnan(wall) else f"{'>= ' if row.wall_lower_bound else ''}{wall:.0f} s",
        ]
        body.append(cells)
    return markdown([header, *body]), [header, *body]


def markdown(cells: list[list[str]]) -> str:
    """A Markdown table from ``[header, *rows]``."""
    header, *body = cells
    md = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    md += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(md)


def comparison(metrics: list[str], rows: list[Row], reference: str) -> tuple[str, list[list[str]]]:
    """The differences to ``reference`` with Welch's p-values, as Markdown and cells."""
    from intentlab.significance import comparison_rows

    cells = [[f"vs {reference}", *metrics], *comparison_rows(metrics, rows, reference)]
    return markdown(cells), cells


def trunk_comparison(
    metrics: list[str], rows: list[Row], reference: str, shared_upstream: bool = False
) -> str:
    """For a sweep whose variants start from an upstream child of their seed
    (``shared_upstream``: the sweep file has ``checkpoints``) or that has restarts (seed labels
    ``<seed>r<r>``), the Markdown paragraph and table of the differences to ``reference`` per
    upstream seed (each side's mean over its restarts) with a paired t-test over those seeds and
    a test with them held fixed; an empty string otherwise."""
    from intentlab.significance import trunk_comparison_rows, trunk_of

    restarts = any(trunk_of(seed) != seed for row in rows for seed in row.seeds)
    if not (restarts or shared_upstream):
        return ""
    cells = [[f"vs {reference}", *metrics], *trunk_comparison_rows(metrics, rows, reference)]
    why = (
        "The restarts of a seed share its upstream checkpoint, so Welch's test above counts them "
        "as independent when they are not."
        if restarts
        else "The variants of a seed start from the same upstream checkpoint, so they are paired."
    )
    return (
        f"\n\n{why} Per upstream seed (trunk), each side's mean over its restarts, the "
        f"difference to {reference}, a paired t-test over the trunks (p: does the ordering "
        "carry over to new trunks; 1 degree of freedom fewer than trunks) and a t-test with the "
        "trunks held fixed (within p: is it resolved on these trunks; the restarts' spread "
        f"inside each trunk is the error):\n\n{markdown(cells)}"
    )


def bar_figure(metrics: list[str], rows: list[Row]):
    """One panel per metric: a bar per variant (mean, sample-std whiskers) with every run on it
    as a dot, coloured by its seed (the upstream seed, or trunk, for restarts ``<seed>r<r>``), so
    an outlier or a trunk effect shows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from intentlab.significance import trunk_of

    fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics) + 1, 3.2), squeeze=False)
    names = [r.variant for r in rows]
    trunks = sorted({trunk_of(seed) for r in rows for seed in r.by_seed})
    colours = {t: plt.get_cmap("tab10")(i % 10) for i, t in enumerate(trunks)}
    for ax, metric in zip(axes[0], metrics):
        stats = [mean_std(r.values.get(metric, [])) for r in rows]
        ax.bar(
            range(len(rows)),
            [s[0] for s in stats],
            yerr=[0.0 if math.isnan(s[1]) else s[1] for s in stats],
            capsize=3,
            color="tab:blue",
            alpha=0.45,
        )
        for i, trunk in enumerate(trunks):  # side by side, so equal values stay visible
            offset = 0.5 * (i - (len(trunks) - 1) / 2) / max(len(trunks), 2)
            points = [
                (x + offset, values[metric])
                for x, row in enumerate(rows)
                for seed, values in row.by_seed.items()
                if trunk_of(seed) == trunk and metric in values
            ]
            if points:
                xs, ys = zip(*points)
                ax.scatter(xs, ys, s=14, color=colours[trunk], zorder=3, label=f"seed {trunk}")
        ax.set_xticks(range(len(rows)), names, rotation=45, ha="right", fontsize=8)
        ax.set_title(metric, fontsize=9)
    if 1 < len(trunks) <= 10:
        axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def bar_plot(metrics: list[str], rows: list[Row], path: Path) -> None:
    """:func:`bar_figure` written to ``path``."""
    import matplotlib.pyplot as plt

    fig = bar_figure(metrics, rows)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="intentlab report", description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", help="sweep name or sweep YAML file")
    parser.add_argument(
        "--metrics", nargs="*", default=None, help="metrics to show (default: the sweep file's)"
    )
    parser.add_argument("--out", default=None, help="output folder (default: reports/<sweep>)")
    parser.add_argument(
        "--reference",
        default=None,
        help="variant to test the others against (default: the sweep file's reference)",
    )
    parser.add_argument(
        "--retests",
        action="store_true",
        help="fill a metric a child's own test did not log (one added since it ran) from the "
        "newest finished run tagged tested_from_run_id with the child's run id (a later "
        "`intentlab test --ckpt_path` of its checkpoint); such cells are marked and the runs and "
        "their changed settings listed",
    )
    args = parser.parse_args(argv)
    metrics, reference = args.metrics, args.reference
    name, sweep = args.sweep, None
    if name.endswith((".yaml", ".yml")):
        sweep = Sweep.load(name)
        name, metrics, reference = (
            sweep.name,
            metrics or sweep.metrics,
            reference or sweep.reference,
        )
    client, parent, metrics, rows = collect(name, metrics, retests=args.retests)
    warn_unlogged(metrics, rows)
    if sweep is None:
        sweep = logged_sweep(client, parent)
    if reference is None:
        reference = sweep.reference if sweep is not None else None
    shared_upstream = sweep is not None and any(
        (spec or {}).get("checkpoints") for spec in sweep.variants.values()
    )
    md, cells = table(metrics, rows)
    md += retest_notes(metrics, rows)
    if reference is not None and rows:
        versus_md, versus = comparison(metrics, rows, reference)
        md += f"\n\nDifference to {reference} (mean over seeds) and Welch's t-test p-value:\n\n{versus_md}"
        md += trunk_comparison(metrics, rows, reference, shared_upstream)
    else:
        versus = None
    out = Path(args.out or Path("reports") / name)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(md + "\n")
    with open(out / "report.csv", "w", newline="") as f:
        csv.writer(f).writerows(cells)
    if versus is not None:
        with open(out / "comparison.csv", "w", newline="") as f:
            csv.writer(f).writerows(versus)
    if rows:
        bar_plot(metrics, rows, out / "report.png")
    for file in ("report.md", "report.csv", "comparison.csv", "report.png"):
        if (out / file).exists():
            client.log_artifact(parent.info.run_id, str(out / file), "report")
    print(
        f"\n{name} (parent run {parent.info.run_id})\n\n{md}\n\nwritten to {out}/ and logged to the parent run"
    )
    print(f"open the dashboard: {dashboard_command()}")


def dashboard_command() -> str:
    from intentlab.tracking_store import active_tracking_uri

    uri = active_tracking_uri()
    if uri.startswith("sqlite:///"):
        return f".venv/bin/mlflow ui --backend-store-uri {uri} --host 127.0.0.1 --port 5000  (then http://127.0.0.1:5000)"
    return f"open {uri} in a browser"
