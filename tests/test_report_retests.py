"""``intentlab report --retests``: a metric added after a sweep child ran is filled from a later
test of the child's checkpoint (a run tagged ``tested_from_run_id``), never replacing the child's
own numbers, and the table marks the cell and names the run, its checkpoint and its changed
settings. A test taken while the child trained, or a failed one, is passed over; a child adopted
from another sweep finds the tests of the run it was copied from; a retest is never a child."""

from mlflow import MlflowClient

from intentlab.report import RETEST_MARK, collect, retest_notes, table
from intentlab.sweep import PARENT_TAG, SEED_TAG, VARIANT_TAG
from intentlab.sweep_reuse import REUSED_TAG
from intentlab.tracking_store import TESTED_FROM_TAG


def finished_run(client, experiment, span_ms, tags, metrics, params=None, status="FINISHED"):
    start, end = span_ms
    run = client.create_run(experiment, start_time=start, tags=tags)
    for key, value in metrics.items():
        client.log_metric(run.info.run_id, key, value)
    for key, value in (params or {}).items():
        client.log_param(run.info.run_id, key, value)
    client.set_terminated(run.info.run_id, status=status, end_time=end)
    return run.info.run_id


def store(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    client = MlflowClient(uri)
    sweep = client.create_experiment("table", artifact_location=str(tmp_path / "a"))
    elsewhere = client.create_experiment("table-retest", artifact_location=str(tmp_path / "b"))
    parent = client.create_run(sweep, tags={PARENT_TAG: "table"}).info.run_id
    return client, sweep, elsewhere, parent


def test_retests_fill_only_missing_metrics_from_the_newest_finished_retest(tmp_path, monkeypatch):
    client, sweep, elsewhere, parent = store(tmp_path, monkeypatch)
    params = {"model.k": "1", "trainer.x": "a", "ckpt_path": "None"}

    def child(seed, metrics):
        tags = {"mlflow.parentRunId": parent, VARIANT_TAG: "ours", SEED_TAG: str(seed)}
        return finished_run(client, sweep, (0, 1_000), tags, metrics, params)

    old = child(0, {"test/old": 5.0})  # ran before test/new existed
    child(1, {"test/old": 6.0, "test/new": 3.0})
    retest = {TESTED_FROM_TAG: old}
    # the newest finished retest started after the child ended counts; not an older one, a newer
    # failed one, or one taken while the child still trained (an earlier checkpoint)
    finished_run(client, elsewhere, (1_500, 2_000), retest, {"test/new": 7.0}, {"model.k": "1"})
    newest = finished_run(
        client,
        elsewhere,
        (2_500, 3_000),
        retest,
        {"test/new": 1.0, "test/old": 99.0},  # its test/old must not replace the child's
        {"model.k": "2", "trainer.x": "b", "ckpt_path": "ckpts/best.ckpt"},
    )
    finished_run(client, elsewhere, (3_500, 4_000), retest, {"test/new": 100.0}, status="FAILED")
    finished_run(client, elsewhere, (500, 5_000), retest, {"test/new": 200.0})

    _, _, _, (plain,) = collect("table", ["test/old", "test/new"])
    assert plain.values["test/new"] == [3.0] and plain.retests == {}
    assert sorted(plain.values["test/old"]) == [5.0, 6.0]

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
    assert f"ours seed 0: test/new from run {newest}, a test of ckpts/best.ckpt" in notes
    assert "model.k 1 -> 2" in notes
    assert retest_notes(["test/old"], [row]) == ""  # nothing shown was filled


def test_a_finished_retest_with_the_childs_tags_is_not_counted_as_the_child(tmp_path, monkeypatch):
    client, sweep, _, parent = store(tmp_path, monkeypatch)
    tags = {"mlflow.parentRunId": parent, VARIANT_TAG: "ours", SEED_TAG: "0"}
    child = finished_run(client, sweep, (0, 1_000), tags, {"test/old": 5.0})
    finished_run(client, sweep, (2_000, 3_000), {**tags, TESTED_FROM_TAG: child}, {"test/old": 9.0})
    _, _, _, (row,) = collect("table", ["test/old"])
    assert row.values["test/old"] == [5.0] and row.seeds == ["0"]


def test_an_adopted_child_finds_the_tests_of_the_run_it_was_copied_from(tmp_path, monkeypatch):
    client, sweep, elsewhere, parent = store(tmp_path, monkeypatch)
    source = finished_run(client, elsewhere, (0, 1_000), {}, {"test/old": 5.0})
    copy = {"mlflow.parentRunId": parent, VARIANT_TAG: "ours", SEED_TAG: "0", REUSED_TAG: source}
    finished_run(client, sweep, (2_000, 2_100), copy, {"test/old": 5.0})
    # its checkpoint holds the source's run id, so the later test is tagged with that
    retest = finished_run(
        client, elsewhere, (1_500, 1_800), {TESTED_FROM_TAG: source}, {"test/new": 4.0}
    )
    _, _, _, (row,) = collect("table", ["test/old", "test/new"], retests=True)
    assert row.values["test/new"] == [4.0] and row.retests["0"].run_id == retest


def test_the_sweep_runner_takes_no_retest_for_an_attempt_of_its_child(tmp_path, monkeypatch):
    """A retest run from the child's logged config carries its parent and hash: it must neither
    count as the child finished nor be marked KILLED when a runner starts."""
    from types import SimpleNamespace

    from intentlab.sweep import HASH_TAG
    from intentlab.sweep_runner import SweepRunner

    client, sweep, _, parent = store(tmp_path, monkeypatch)
    tags = {"mlflow.parentRunId": parent, VARIANT_TAG: "ours", SEED_TAG: "0", HASH_TAG: "h"}
    child = client.create_run(sweep, tags=tags).info.run_id  # killed with its runner: RUNNING
    retest = client.create_run(sweep, tags={**tags, TESTED_FROM_TAG: child}).info.run_id
    runner = SweepRunner(SimpleNamespace(name="table"), [])
    runner._client, runner._experiment_id, runner.parent_id = client, sweep, parent
    assert [r.info.run_id for r in runner.child_runs(child=SimpleNamespace(config_hash="h"))] == [
        child
    ]
    assert runner.mark_running_children() == 1
    assert client.get_run(child).info.status == "KILLED"
    assert client.get_run(retest).info.status == "RUNNING"
