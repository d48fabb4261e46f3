"""The MA-AIRL configs through the real CLI at a tiny size: generated HighD-style data, Algorithm 1
with manual optimisation, the Table 1 test metrics and figures in MLflow; and a real-HighD folder
with a broken file fails before training, naming the file and the column."""

import pandas as pd
import pytest
import yaml
from conftest import REPO, run_here
from mlflow import MlflowClient

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI

MAAIRL = REPO / "configs" / "maairl"
TINY = {
    "trainer": {
        "max_epochs": 1,
        "limit_train_batches": 3,
        "limit_val_batches": 2,
        "limit_test_batches": 2,
        "enable_progress_bar": False,
        "enable_model_summary": False,
    },
    "data": {
        "init_args": {
            "recordings": 3,
            "duration": 12.0,
            "section_length": 200.0,
            "flow": 1.0,
            "steps": 6,
            "scene_stride": 3,
            "batch_size": 4,
        }
    },
    "model": {"init_args": {"hidden": 16, "eval_samples": 3}},
}


def test_maairl_fit_logs_table1_metrics_and_figures(workdir):
    tiny = workdir / "tiny.yaml"
    tiny.write_text(yaml.safe_dump(TINY))
    run_here(
        [
            "fit",
            "--config",
            str(MAAIRL / "base.yaml"),
            "--config",
            str(MAAIRL / "w_latent.yaml"),
            "--config",
            str(tiny),
        ],
        workdir,
    )
    client = MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")
    run = client.search_runs([client.get_experiment_by_name("maairl-traffic").experiment_id])[0]
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    for key in (
        "test/ade_min",
        "test/fde_min",
        "test/speed_min",
        "test/speed_max",
        "test/bad_final_rate",
        "test/expert_speed_min",
        "test/expert_bad_final_rate",
        "test/style_r2_desired_speed",
        "train/loss_d_epoch",
    ):
        assert key in m, key
    assert m["test/expert_bad_final_rate"] == 0.0 and m["test/fde_min"] >= 0.0
    figures = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {"figures/traffic_rollouts.png", "figures/traffic_reward.png"} <= figures
    assert run.data.tags.get("data_fingerprint", "").startswith(tuple("0123456789abcdef"))


def test_a_broken_highd_folder_fails_before_training(workdir):
    tiny = workdir / "tiny.yaml"
    tiny.write_text(yaml.safe_dump(TINY))
    run_here(
        ["data", "traffic", "--recordings", "3", "--duration", "12", "--section_length", "200"],
        workdir,
    )
    generated = next((workdir / "data").glob("traffic-*"))
    highd = workdir / "highd"
    highd.mkdir()
    for f in generated.glob("0*_*.csv"):
        (highd / f.name).write_bytes(f.read_bytes())
    tracks = pd.read_csv(highd / "02_tracks.csv").drop(columns=["laneId"])
    tracks.to_csv(highd / "02_tracks.csv", index=False)
    proc = run_here(
        [
            "fit",
            "--config",
            str(MAAIRL / "base.yaml"),
            "--config",
            str(MAAIRL / "w_latent.yaml"),
            "--config",
            str(tiny),
            "--data.init_args.highd_dir",
            str(highd),
        ],
        workdir,
        check=False,
    )
    assert proc.returncode != 0
    assert "02_tracks.csv: missing column(s) laneId" in proc.stderr
    assert (
        "Epoch 0" not in proc.stderr and not (workdir / "checkpoints" / "maairl-traffic").exists()
    )
