"""The video world-model configs through the real CLI at a tiny size: generated towel_pick-style
data, training with GECO and the rollout curriculum, the Table 1 test metrics and figures in
MLflow; a malformed HDF5 file and a trainer in inference mode fail before training."""

import math

import h5py
import numpy as np
import pytest
import yaml
from conftest import REPO, run_here
from mlflow import MlflowClient

from lightning_modules.metrics.video import FVDNotComputedWarning

OCSSM = REPO / "configs" / "ocssm"
TINY = {
    "trainer": {
        "max_epochs": 1,
        "max_steps": 3,
        "limit_val_batches": 1,
        "limit_test_batches": 2,
        "val_check_interval": None,
        "log_every_n_steps": 1,
        "enable_progress_bar": False,
        "enable_model_summary": False,
    },
    "data": {
        "init_args": {
            "episodes": 6,
            "test_episodes": 2,
            "frames": 6,
            "image_size": 16,
            "rollout": 3,
            "curriculum": [[0, 1], [2, 3]],
            "clip_stride": 3,
            "batch_size": 2,
        }
    },
    "model": {
        "init_args": {"image_size": 16, "latent_dim": 8, "eval_rollouts": 3, "geco_warm_start": 1}
    },
}


def model_configs(variant: str) -> list[str]:
    """The base, the model class's own file (ssm.yaml for ours and OP3-style) and the variant."""
    files = (
        ["base.yaml", "vrnn.yaml"]
        if variant == "vrnn"
        else ["base.yaml", "ssm.yaml", f"{variant}.yaml"]
    )
    return [arg for name in files for arg in ("--config", str(OCSSM / name))]


def tiny_config(workdir, model_extra=None):
    tiny = yaml.safe_load(yaml.safe_dump(TINY))
    tiny["model"]["init_args"].update(model_extra or {})
    path = workdir / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny))
    return path


def latest_run(workdir):
    client = MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")
    run = client.search_runs([client.get_experiment_by_name("ocssm-video").experiment_id])[0]
    return client, run


@pytest.mark.slow
@pytest.mark.parametrize(
    "variant,extra", [("ours", {"slots": 3, "hidden": 16}), ("vrnn", {"hidden": 16})]
)
def test_fit_logs_table1_metrics_and_figures(workdir, variant, extra):
    tiny = tiny_config(workdir, extra)
    with pytest.warns(FVDNotComputedWarning, match="FVD is NOT computed"):
        run_here(["fit", *model_configs(variant), "--config", str(tiny)], workdir)
    client, run = latest_run(workdir)
    assert run.info.status == "FINISHED"
    m = run.data.metrics
    for key in (
        "test/ssim_best",
        "test/psnr_best",
        "test/diversity_ssim",
        "val/nll_per_frame",
        "train/geco_weight",
        "test/copy_last_ssim",
        "test/copy_last_psnr",
        "test/filtered_ssim",
        "test/filtered_psnr",
    ):
        assert key in m, key
    assert "test/fvd" not in m  # never a number without I3D weights
    assert 0.0 <= m["test/diversity_ssim"] <= 1.0 and m["test/ssim_best"] >= m["test/ssim_worst"]
    assert 0.0 < m["test/copy_last_ssim"] <= 1.0 and 5.0 < m["test/copy_last_psnr"] < 100.0
    assert 0.0 < m["test/filtered_ssim"] <= 1.0 and 5.0 < m["test/filtered_psnr"] < 100.0
    horizons = [p.value for p in client.get_metric_history(run.info.run_id, "train/horizon")]
    assert horizons and horizons[0] == 1.0  # the curriculum starts with one rollout frame
    figures = {a.path for a in client.list_artifacts(run.info.run_id, "figures")}
    assert {"figures/rollouts_clip0.png", "figures/rollouts_clip0.gif"} <= figures
    assert ("figures/slots_clip0.png" in figures) == (variant == "ours")
    # object discovery against the generated ground truth, for the slot model only
    discovery = ("val/fg_ari", "test/fg_ari", "test/fg_ari_first_frame", "test/mask_entropy")
    discovery = (
        *discovery,
        "train/mask_entropy",
        "val/fg_ari_first_frame_mean",
        "val/fg_ari_predicted",
        "test/fg_ari_predicted",
    )
    means = ("test/fg_ari_mean", "val/fg_ari_mean", "val/mask_entropy_mean")
    for key in (*discovery, "test/segment_iou", "test/segments_found", *means):
        assert (key in m) == (variant == "ours"), key
    if variant == "ours":
        assert (
            -1.0 <= m["test/fg_ari"] <= 1.0 and 0.0 <= m["test/mask_entropy"] <= math.log(3) + 1e-4
        )
        assert 0.0 < m["test/segment_iou"] <= 1.0 and 0.0 <= m["test/segments_found"] <= 1.0
        assert -1.0 <= m["test/fg_ari_mean"] <= 1.0 and "test/segments_found_mean" in m


@pytest.mark.slow
def test_a_malformed_h5_file_fails_before_training(workdir):
    bad = workdir / "towel_pick_bad.h5"
    with h5py.File(bad, "w") as f:
        for split in ("train", "test"):
            f.create_dataset(f"{split}/imgs", data=np.zeros((6, 3, 16, 16, 3), np.uint8))
            f.create_dataset(f"{split}/actions", data=np.zeros((6, 3, 5), np.float32))  # 5 != 4
    tiny = tiny_config(workdir, {"slots": 3, "hidden": 16})
    proc = run_here(
        [
            "fit",
            *model_configs("ours"),
            "--config",
            str(tiny),
            "--data.init_args.towel_pick_file",
            str(bad),
        ],
        workdir,
        check=False,
    )
    assert proc.returncode != 0
    assert "actions" in proc.stderr and "towel_pick_bad.h5" in proc.stderr
    assert not (workdir / "checkpoints" / "ocssm-video").exists()


@pytest.mark.slow
def test_inference_mode_is_refused_with_the_fix(workdir):
    tiny = tiny_config(workdir, {"slots": 3, "hidden": 16})
    proc = run_here(
        ["fit", *model_configs("ours"), "--config", str(tiny), "--trainer.inference_mode", "true"],
        workdir,
        check=False,
    )
    assert proc.returncode != 0 and "inference_mode: false" in proc.stderr


def write_frames(path, side):
    with h5py.File(path, "w") as f:
        for split in ("train", "test"):
            f.create_dataset(f"{split}/imgs", data=np.zeros((6, 3, side, side, 3), np.uint8))
            f.create_dataset(f"{split}/actions", data=np.zeros((6, 3, 4), np.float32))


@pytest.mark.parametrize("variant, side", [("ours", 24), ("vrnn", 64)])
def test_frames_of_another_size_than_the_model_fail_before_training_naming_both(
    workdir, variant, side
):
    from intentlab.cli import IntentlabCLI

    path = workdir / f"frames{side}.h5"
    write_frames(path, side)
    tiny = tiny_config(workdir, {"hidden": 16})
    with pytest.raises(
        ValueError,
        match=rf"data.init_args.towel_pick_file={path} gives frames of {side} x {side} but "
        rf"model.init_args.image_size=16 .* set model.init_args.image_size: {side}",
    ):
        IntentlabCLI(
            args=[
                "fit",
                *model_configs(variant),
                "--config",
                str(tiny),
                "--data.init_args.towel_pick_file",
                str(path),
            ]
        )
    store = MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")
    # no run was opened
    assert not store.search_runs([e.experiment_id for e in store.search_experiments()])
    with pytest.raises(ValueError, match=r"data.init_args.image_size=32 gives frames of 32 x 32"):
        IntentlabCLI(
            args=[
                "fit",
                *model_configs(variant),
                "--config",
                str(tiny),
                "--data.init_args.image_size",
                "32",
            ]
        )
    assert not (workdir / "data").exists()  # refused before generating anything


def test_zero_training_rollouts_are_refused_naming_the_field():
    from lightning_modules.object_centric_ssm import ObjectCentricSSM

    with pytest.raises(
        ValueError, match=r"model.train_rollouts \(J\): every value must be >= 1, got \[0, 0\]"
    ):
        ObjectCentricSSM(slots=2, latent_dim=4, image_size=8, hidden=8, train_rollouts=[[0, 0]])
