"""``reuse:``: a sweep adopts the children another sweep has finished with the same settings,
seed and upstream training, instead of training them again; the rest it trains, from the adopted
checkpoints where they start from one."""

import os

import pytest
import yaml
from conftest import GOAL, run_here
from mlflow import MlflowClient
from test_sweep import children, write_sweep

from intentlab.sweep import Sweep
from intentlab.sweep_reuse import REUSED_TAG, lineage_key


def test_lineage_key_ignores_which_sweep_holds_the_checkpoint_but_not_what_it_holds():
    resolved = "model:\n  init_trunk_from: {}\n  alpha: 0.5\n"
    here = lineage_key(
        resolved.format("checkpoints/a/nn-seed0-1/last.ckpt"),
        {"checkpoints/a/nn-seed0-1/last.ckpt": "k1"},
    )
    there = lineage_key(
        resolved.format("checkpoints/b/nn-seed0-2/last.ckpt"),
        {"checkpoints/b/nn-seed0-2/last.ckpt": "k1"},
    )
    other_trunk = lineage_key(
        resolved.format("checkpoints/b/nn-seed0-2/last.ckpt"),
        {"checkpoints/b/nn-seed0-2/last.ckpt": "k2"},
    )
    other_alpha = lineage_key(
        resolved.replace("0.5", "0.6").format("checkpoints/a/nn-seed0-1/last.ckpt"),
        {"checkpoints/a/nn-seed0-1/last.ckpt": "k1"},
    )
    assert here == there
    assert len({here, other_trunk, other_alpha}) == 3


def with_reuse(path, reuse):
    spec = yaml.safe_load(path.read_text())
    spec["reuse"] = reuse
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def test_reuse_must_name_existing_sweep_files(workdir):
    path = write_sweep(workdir, "reusing", {"nn": {"configs": [str(GOAL / "nn.yaml")]}}, seeds=[0])
    with pytest.raises(FileNotFoundError, match="reuse names sweep file missing.yaml"):
        Sweep.load(with_reuse(path, ["missing.yaml"]))
    with pytest.raises(ValueError, match="'reuse' must be a list"):
        Sweep.load(with_reuse(path, "other.yaml"))


@pytest.mark.slow  # end-to-end runs through the real CLI
def test_a_sweep_adopts_the_same_children_another_finished_and_trains_the_rest(workdir):
    """The first sweep also shows ``checkpoints:`` at work; the second adopts its two children."""
    chain = {
        "nn": {"configs": [str(GOAL / "nn.yaml")]},
        "ids-from-nn": {
            "configs": [str(GOAL / "ids.yaml")],
            "checkpoints": {"model.init_args.init_trunk_from": "nn"},
        },
    }
    first = write_sweep(workdir, "first", chain, seeds=[0], keep_order=True)
    proc = run_here(["sweep", str(first), "--workers", "2"], workdir, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    # ``checkpoints:`` hands ids-from-nn the best.ckpt of nn (same seed), which ran first though
    # two workers were free
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    source = {r.data.tags["variant"]: r for r in children(client, "first")}
    assert source["nn"].info.status == source["ids-from-nn"].info.status == "FINISHED"
    assert source["nn"].info.end_time <= source["ids-from-nn"].info.start_time
    import torch

    nn_dir = next((workdir / "checkpoints" / "first").glob("nn-seed0-*"))
    ids_dir = next((workdir / "checkpoints" / "first").glob("ids-from-nn-seed0-*"))
    hparams = torch.load(ids_dir / "last.ckpt", map_location="cpu", weights_only=False)
    assert hparams["hyper_parameters"]["init_trunk_from"] == str(
        nn_dir.relative_to(workdir) / "best.ckpt"
    )
    (top_k,) = nn_dir.glob("epoch=*.ckpt")  # nn's state selected by its monitor
    assert (nn_dir / "best.ckpt").samefile(top_k)
    more = {
        **chain,
        "ids-from-nn-alpha": {
            "configs": [str(GOAL / "ids.yaml")],
            "checkpoints": {"model.init_args.init_trunk_from": "nn"},
            "overrides": {"model.init_args.alpha": 0.4},
        },
    }
    second = with_reuse(
        write_sweep(workdir, "second", more, seeds=[0], keep_order=True), [str(first)]
    )
    proc = run_here(["sweep", str(second), "--workers", "1"], workdir, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    runs = {r.data.tags["variant"]: r for r in children(client, "second")}
    assert set(runs) == {"nn", "ids-from-nn", "ids-from-nn-alpha"}
    assert all(r.info.status == "FINISHED" for r in runs.values())
    (parent,) = {r.data.tags["mlflow.parentRunId"] for r in runs.values()}
    for variant in ("nn", "ids-from-nn"):  # adopted: the source's run, copied under this parent
        run, was = runs[variant], source[variant]
        assert run.data.tags[REUSED_TAG] == was.info.run_id
        assert run.data.tags["sweep"] == "second"
        assert run.data.metrics == was.data.metrics
        assert [m.step for m in client.get_metric_history(run.info.run_id, "epoch")] == [
            m.step for m in client.get_metric_history(was.info.run_id, "epoch")
        ]
        assert {a.path for a in client.list_artifacts(run.info.run_id)} == {
            a.path for a in client.list_artifacts(was.info.run_id)
        }
        folder = next((workdir / "checkpoints" / "second").glob(f"{variant}-seed0-*"))
        assert (folder / "last.ckpt").is_file()
    # the new variant trained here, from the adopted trunk in this sweep's own folder
    assert REUSED_TAG not in runs["ids-from-nn-alpha"].data.tags
    trained = next((workdir / "checkpoints" / "second").glob("ids-from-nn-alpha-seed0-*"))
    hparams = torch.load(trained / "last.ckpt", map_location="cpu", weights_only=False)
    assert hparams["hyper_parameters"]["init_trunk_from"].startswith("checkpoints/second/nn-seed0-")
    assert proc.stdout.count("reused first's") == 2
    # run again: nothing left to do, nothing adopted twice
    proc = run_here(["sweep", str(second), "--workers", "1"], workdir, check=False)
    assert proc.returncode == 0 and "reused" not in proc.stdout
    assert len(children(client, "second")) == 3
    assert parent == runs["nn"].data.tags["mlflow.parentRunId"]
