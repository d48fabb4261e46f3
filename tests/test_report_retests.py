"""``intentlab report --retests``: a metric added after a sweep child ran is filled from a later
test of the child's checkpoint (a run tagged ``tested_from_run_id``), never replacing the child's
own numbers, and the table marks the cell and names the run and its changed settings."""

from mlflow import MlflowClient

from intentlab.report import RETEST_MARK, collect, retest_notes, table
from intentlab.sweep import PARENT_TAG, SEED_TAG, VARIANT_TAG
from intentlab.tracking_store import TESTED_FROM_TAG


def finished_run(client, experiment, end_ms, tags, metrics, params=None, status="FINISHED"):
    run = client.create_run(experiment, tags=tags)
    for key, value in metrics.items():
        client.log_metric(run.info.run_id, key, value)
    for key, value in (params or {}).items():
        client.log_param(run.info.run_id, key, value)
    client.set_terminated(run.info.run_id, status=status, end_time=end_ms)
    return run.info.run_id


def test_retests_fill_only_missing_metrics_from_the_newest_finished_retest(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(uri)
    sweep = client.create_experiment("table", artifact_location=str(tmp_path / "a"))
    elsewhere = client.create_experiment("table-retest", artifact_location=str(tmp_path / "b"))
    parent = client.create_run(sweep, tags={PARENT_TAG: "table"}).info.run_id

    def child(seed, metrics):
        tags = {"mlflow.parentRunId": parent, VARIANT_TAG: "ours", SEED_TAG: str(seed)}
        return finished_run(client, sweep, 1_000, tags, metrics, {"model.k": "1", "trainer.x": "a"})

    old = child(0, {"test/old": 5.0})  # ran before test/new existed
    child(1, {"test/old": 6.0, "test/new": 3.0})
    retest = {TESTED_FROM_TAG: old}
    # the newest finished retest counts; an older one and a newer failed one do not
    finished_run(client, elsewhere, 2_000, retest, {"test/new": 7.0}, {"model.k": "1"})
    newest = finished_run(
        client,
        elsewhere,
        3_000,
        retest,
        {"test/new": 1.0, "test/old": 99.0},  # its test/old must not replace the child's
        {"model.k": "2", "trainer.x": "b"},
    )
    finished_run(client, elsewhere, 4_000, retest, {"test/new": 100.0}, status="FAILED")

    _, _, _, (plain,) = collect("table", ["test/old", "test/new"])
    assert plain.values["test/new"] == [3.0] and plain.retests == {}

    _, _, metrics, (row,) = collect("table", ["test/old", "test/new"], retests=True)
    assert sorted(row.values["test/new"]) == [1.0, 3.0]
    assert sorted(row.values["test/old"]) == [5.0, 6.0]
    assert list(row.retests) == ["0"]
    assert row.retests["0"].run_id == newest and row.retests["0"].metrics == ["test/new"]
    assert row.retests["0"].differences == ["model.k 1 -> 2"]  # trainer settings left out
    _, (_, cells) = table(metrics, [row])
    assert cells[1].startswith("5.500 ± ") and RETEST_MARK not in cells[1]
    assert cells[2] == f"2.000 ± 1.414 {RETEST_MARK}"
    notes = retest_notes(metrics, [row])
    assert f"ours seed 0: test/new from run {newest}" in notes and "model.k 1 -> 2" in notes
    assert retest_notes(["test/old"], [row]) == ""  # nothing shown was filled
