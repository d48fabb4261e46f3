"""scripts/probe_curves.py: reads each named run's metric history from the store in step order,
draws them, and refuses an unknown run or metric naming it."""

import sys
from pathlib import Path

import mlflow
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import probe_curves  # noqa: E402
from test_discovery_probe import restore_tracking_uri  # noqa: E402, F401


def test_curves_come_back_in_step_order_and_are_drawn(monkeypatch, tmp_path):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("probes")
    for name, values in (("a", [0.1, 0.3]), ("b", [0.0, 0.2])):
        with mlflow.start_run(run_name=name):
            for step, value in zip((2000, 1000), values):  # logged out of order
                mlflow.log_metric("fg_ari", value, step=step)
    curves = probe_curves.run_curves("probes", ["a", "b"], "fg_ari")
    assert curves == {"a": [(1000, 0.3), (2000, 0.1)], "b": [(1000, 0.2), (2000, 0.0)]}
    with pytest.raises(SystemExit, match="probes: no run named 'c'"):
        probe_curves.run_curves("probes", ["c"], "fg_ari")
    with pytest.raises(SystemExit, match="probes/a: no metric 'nll'"):
        probe_curves.run_curves("probes", ["a"], "nll")
    out = tmp_path / "curves.png"
    argv = ["probe_curves.py", "--experiment", "probes", "--runs", "a", "b", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    probe_curves.main()
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_onset_is_the_first_step_above_the_threshold_and_printed(monkeypatch, tmp_path, capsys):
    points = [(500, 0.04), (1000, 0.05), (1500, 0.12), (2000, 0.08), (2500, 0.3)]
    assert probe_curves.onset_step(points, 0.1) == 1500
    assert probe_curves.onset_step(points, 0.12) == 2500  # strictly above
    assert probe_curves.onset_step(points, 0.5) is None
    table = probe_curves.onset_table({"a": points, "b": points[:2]}, "object_iou", 0.1)
    assert table.splitlines() == [
        "first step with object_iou > 0.1:",
        "  a: 1,500 (last step logged 2,500)",
        "  b: not yet (last step logged 1,000)",
    ]
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("probes")
    with mlflow.start_run(run_name="a"):
        for step, value in points:
            mlflow.log_metric("object_iou", value, step=step)
    argv = ["probe_curves.py", "--experiment", "probes", "--runs", "a", "--metric", "object_iou"]
    monkeypatch.setattr(sys, "argv", [*argv, "--onset", "0.1"])
    probe_curves.main()  # a table and no figure: --out is optional with --onset
    assert "a: 1,500 (last step logged 2,500)" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match="give --out"):
        probe_curves.main()


def test_minutes_put_each_step_at_the_runs_clock_and_refuse_a_step_without_one(
    monkeypatch, tmp_path
):
    points = [(500, 0.1), (1000, 0.4)]
    assert probe_curves.in_minutes(points, [(1000, 300.0), (500, 90.0)], "a") == [
        (1.5, 0.1),
        (5.0, 0.4),
    ]
    with pytest.raises(SystemExit, match="a: no 'seconds' logged at step 1,000"):
        probe_curves.in_minutes(points, [(500, 90.0)], "a")
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("probes")
    with mlflow.start_run(run_name="a"):
        for (step, value), seconds in zip(points, (90.0, 300.0)):
            mlflow.log_metrics({"fg_ari": value, "seconds": seconds}, step=step)
    out = tmp_path / "minutes.png"
    argv = ["probe_curves.py", "--experiment", "probes", "--runs", "a", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", [*argv, "--against", "minutes"])
    probe_curves.main()
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    drawn = []
    monkeypatch.setattr(
        probe_curves.plt.Axes, "plot", lambda self, x, y, **kw: drawn.append((x, y, kw["label"]))
    )
    two = [*argv, "--against", "minutes", "--metric", "fg_ari", "seconds"]
    monkeypatch.setattr(sys, "argv", two)
    probe_curves.main()  # two metrics of one run: two curves on the run's clock
    assert drawn == [
        ((1.5, 5.0), (0.1, 0.4), "a: fg_ari"),
        ((1.5, 5.0), (90.0, 300.0), "a: seconds"),
    ]
    monkeypatch.setattr(sys, "argv", [*two, "--labels", "only one"])
    with pytest.raises(SystemExit, match="--labels has 1 entries for 1 --runs x 2 --metric"):
        probe_curves.main()
