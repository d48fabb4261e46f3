"""A metric of several probe runs against the training step, in one figure.

The discovery probe and the decoder oracle log one MLflow run each; this draws their curves
(``fg_ari`` by default) side by side, each run labelled by its name, from this checkout's store:

    .venv/bin/python scripts/probe_curves.py --experiment ocssm-discovery-probe \\
        --runs 16px-factorised-pytorch-init 16px-pytorch-lr1e-3-seed0 --out curves.png

With ``--onset T`` it also prints, for each run, the first logged step at which the metric
exceeds T: with ``--metric object_iou --onset 0.1``, the step at which discovery leaves the
table-only state (there the objects' best slot IoU stays near 0.04).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mlflow  # noqa: E402

from intentlab.tracking_store import active_tracking_uri  # noqa: E402


def run_curves(experiment: str, names: list[str], metric: str) -> dict[str, list[tuple]]:
    """``name -> [(step, value), ...]`` of the newest run of each name; a name with no run, or a
    run without the metric, is refused naming it and the experiment."""
    client = mlflow.tracking.MlflowClient(active_tracking_uri())
    found = client.get_experiment_by_name(experiment)
    if found is None:
        raise SystemExit(f"no MLflow experiment {experiment!r} in {active_tracking_uri()}")
    curves = {}
    for name in names:
        runs = client.search_runs(
            [found.experiment_id],
            filter_string=f"tags.`mlflow.runName` = '{name}'",
            order_by=["attributes.start_time DESC"],
            max_results=1,
        )
        if not runs:
            raise SystemExit(f"{experiment}: no run named {name!r}")
        history = client.get_metric_history(runs[0].info.run_id, metric)
        if not history:
            raise SystemExit(f"{experiment}/{name}: no metric {metric!r}")
        curves[name] = sorted((m.step, m.value) for m in history)
    return curves


def in_minutes(points: list[tuple], seconds: list[tuple], name: str) -> list[tuple]:
    """``points`` [(step, value), ...] with each step replaced by the run's clock there in
    minutes, read from its ``seconds`` curve [(step, seconds), ...] (the discovery probe logs it
    at every evaluation); a step without a clock reading is refused naming the run."""
    clock = dict(seconds)
    missing = [step for step, _ in points if step not in clock]
    if missing:
        raise SystemExit(f"{name}: no 'seconds' logged at step {missing[0]:,}; plot it by step")
    return [(clock[step] / 60.0, value) for step, value in points]


def onset_step(points: list[tuple], threshold: float) -> int | None:
    """The first step of ``[(step, value), ...]`` (sorted by step) whose value exceeds
    ``threshold``; None when no value does."""
    return next((step for step, value in points if value > threshold), None)


def onset_table(curves: dict[str, list[tuple]], metric: str, threshold: float) -> str:
    """One line a run: its name, the onset step (or "not yet") and the last step logged."""
    lines = [f"first step with {metric} > {threshold:g}:"]
    for name, points in curves.items():
        step = onset_step(points, threshold)
        found = "not yet" if step is None else f"{step:,}"
        lines.append(f"  {name}: {found} (last step logged {points[-1][0]:,})")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--experiment", default="ocssm-discovery-probe")
    parser.add_argument("--runs", nargs="+", required=True, help="run names, one curve each")
    parser.add_argument(
        "--labels", nargs="+", default=None, help="legend text, one per run (and metric)"
    )
    parser.add_argument(
        "--metric",
        nargs="+",
        default=["fg_ari"],
        help="one or more logged metrics: one curve a run and metric (labels run by run)",
    )
    parser.add_argument("--title", default=None)
    parser.add_argument("--onset", type=float, default=None, help="print each run's onset step")
    parser.add_argument("--out", type=Path, default=None, help="write the figure here")
    parser.add_argument(
        "--against",
        choices=("step", "minutes"),
        default="step",
        help="the x axis: the training step, or the run's clock in minutes (its logged seconds: "
        "runs of different speeds compared at equal time)",
    )
    args = parser.parse_args()
    if args.out is None and args.onset is None:
        raise SystemExit("nothing to do: give --out (a figure), --onset (a table) or both")
    count = len(args.runs) * len(args.metric)
    if args.labels is not None and len(args.labels) != count:
        raise SystemExit(
            f"--labels has {len(args.labels)} entries for {len(args.runs)} --runs x "
            f"{len(args.metric)} --metric"
        )
    by_metric = {metric: run_curves(args.experiment, args.runs, metric) for metric in args.metric}
    if args.onset is not None:
        for metric, curves in by_metric.items():
            print(onset_table(curves, metric, args.onset))
    if args.out is None:
        return
    if args.against == "minutes":
        clocks = run_curves(args.experiment, args.runs, "seconds")
        by_metric = {
            metric: {name: in_minutes(points, clocks[name], name) for name, points in c.items()}
            for metric, c in by_metric.items()
        }
    figure, axes = plt.subplots(figsize=(6.4, 3.8))
    series = [(name, metric) for name in args.runs for metric in args.metric]
    for i, (name, metric) in enumerate(series):
        steps, values = zip(*by_metric[metric][name])
        default = name if len(args.metric) == 1 else f"{name}: {metric}"
        axes.plot(steps, values, marker=".", label=args.labels[i] if args.labels else default)
    axes.set_xlabel("training step" if args.against == "step" else "minutes of the run's clock")
    axes.set_ylabel(", ".join(args.metric))
    axes.set_title(args.title or f"{args.experiment}: {', '.join(args.metric)}")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=120, bbox_inches="tight")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
