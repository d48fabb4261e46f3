"""Metric names without hyperparameters: old names (``test/ade_min10``) map to the current ones in
sweep files (with a deprecation warning naming the file) and in runs already in a store."""

import pytest
import yaml
from mlflow import MlflowClient

from intentlab.metric_names import current_metric_name
from intentlab.report import collect
from intentlab.sweep import PARENT_TAG, SEED_TAG, VARIANT_TAG, Sweep


@pytest.mark.parametrize(
    "old, new",
    [
        ("test/ade_min10", "test/ade_min"),
        ("val/fde_min3", "val/fde_min"),
        ("test/ade_min", "test/ade_min"),
        ("test/speed_min", "test/speed_min"),
        ("eval/configs_reaching_2", "eval/configs_reaching_2"),
        ("test/expert_speed_min", "test/expert_speed_min"),
    ],
)
def test_current_names(old, new):
    assert current_metric_name(old) == new


def test_a_sweep_file_with_an_old_name_warns_naming_the_file_and_reports_the_new(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text(
        yaml.safe_dump(
            {"name": "old", "variants": {"a": {}}, "metrics": ["test/ade_min10", "test/speed_min"]}
        )
    )
    with pytest.warns(DeprecationWarning, match=r"old\.yaml.*'test/ade_min10'.*'test/ade_min'"):
        sweep = Sweep.load(path, check_configs=False)
    assert sweep.metrics == ["test/ade_min", "test/speed_min"]


def test_runs_logged_under_the_old_name_report_under_the_new(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(uri)
    exp = client.create_experiment("renamed", artifact_location=str(tmp_path / "artifacts"))
    parent = client.create_run(exp, tags={PARENT_TAG: "renamed"})
    for seed, (old, new) in enumerate([(2.0, None), (None, 4.0)]):
        child = client.create_run(
            exp,
            tags={
                "mlflow.parentRunId": parent.info.run_id,
                VARIANT_TAG: "w_latent",
                SEED_TAG: str(seed),
            },
        )
        if old is not None:
            client.log_metric(child.info.run_id, "test/ade_min10", old)
        else:
            client.log_metric(child.info.run_id, "test/ade_min", new)
        client.set_terminated(child.info.run_id)
    _, _, metrics, rows = collect("renamed", ["test/ade_min"])
    assert metrics == ["test/ade_min"] and [r.variant for r in rows] == ["w_latent"]
    assert sorted(rows[0].values["test/ade_min"]) == [2.0, 4.0]


def test_the_report_names_a_metric_no_run_logged_and_what_they_did_log():
    from intentlab.report import Row, unlogged_metrics

    rows = [Row("a", {"test/ade_min": [1.0], "test/fde_min": [2.0]}, ["0"], [1.0])]
    assert unlogged_metrics(["test/ade_min", "test/ade_mni"], rows) == ["test/ade_mni"]
    assert unlogged_metrics(["test/ade_min"], []) == []  # no runs: nothing to say yet
