"""The reach configs through the real CLI at a tiny size: fit, closed-loop evaluation logged to
MLflow, and an I-SNN whose trunk starts from the deterministic network's checkpoint."""

import pytest
import torch
import yaml
from conftest import REPO, run_cli
from mlflow import MlflowClient

pytestmark = pytest.mark.slow  # end-to-end runs through the real CLI

REACH = REPO / "configs" / "isnn" / "reach"


def tiny_config(folder):
    path = folder / "reach_tiny.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "trainer": {
                    "max_epochs": 1,
                    "enable_progress_bar": False,
                    "enable_model_summary": False,
                    "callbacks": [
                        {
                            "class_path": "lightning_modules.reach_evaluation.ClosedLoopReachEvaluation",
                            "init_args": {
                                "num_configs": 2,
                                "trials": 3,
                                "max_steps": 6,
                                "video_trials": 2,
                            },
                        }
                    ],
                },
                "data": {
                    "init_args": {
                        "num_configs": 4,
                        "window": 4,
                        "batch_size": 8,
                        "val_fraction": 0.25,
                        "cache_dir": "data",
                    }
                },
                "model": {"init_args": {"trunk_channels": [4, 4, 4]}},
            }
        )
    )
    return ["--config", str(path)]


def test_reach_fit_evaluates_in_closed_loop_and_trunk_init_works(workdir):
    tiny = tiny_config(workdir)
    run_cli(
        ["fit", "--config", str(REACH / "base.yaml"), "--config", str(REACH / "nn.yaml"), *tiny],
        workdir,
    )
    nn_ckpt = workdir / "checkpoints" / "isnn-reach" / "reach-nn" / "last.ckpt"
    run_cli(
        [
            "fit",
            "--config",
            str(REACH / "base.yaml"),
            "--config",
            str(REACH / "ids_pretrained.yaml"),
            *tiny,
            "--model.init_args.init_trunk_from",
            str(nn_ckpt),
        ],
        workdir,
    )
    client = MlflowClient(f"sqlite:///{workdir}/mlruns/mlflow.db")
    runs = {
        r.info.run_name: r
        for r in client.search_runs([client.get_experiment_by_name("isnn-reach").experiment_id])
    }
    nn_run = runs["reach-nn"]
    assert nn_run.info.status == "FINISHED"
    metrics = nn_run.data.metrics
    assert 0.0 <= metrics["eval/success_rate"] <= 1.0
    assert sum(metrics[f"eval/configs_reaching_{k}"] for k in range(4)) == 2
    figures = {a.path for a in client.list_artifacts(nn_run.info.run_id, "figures")}
    assert {
        "figures/reach_histogram.png",
        "figures/reach_attention.png",
        "figures/reach_rollouts.gif",
    } <= figures
    ids_run = runs["reach-ids-pretrained"]
    assert ids_run.info.status == "FINISHED"
    # Table 1 compares optimistic and prior z of one I-SNN on the same configurations
    ids_metrics = ids_run.data.metrics
    assert ids_metrics["eval/success_rate"] == ids_metrics["eval/optimistic/success_rate"]
    assert sum(ids_metrics[f"eval/prior/configs_reaching_{k}"] for k in range(4)) == 2
    ids_figures = {a.path for a in client.list_artifacts(ids_run.info.run_id, "figures")}
    assert {
        "figures/reach_histogram_optimistic.png",
        "figures/reach_histogram_prior.png",
    } <= ids_figures
    # the trunk initialisation itself: an I-SNN of the same trunk loads exactly the NN's weights
    from lightning_modules.intention_policy import IntentionPolicy

    nn_state = torch.load(nn_ckpt, map_location="cpu", weights_only=False)["state_dict"]
    # base.yaml's trunk
    ids = IntentionPolicy(
        objective="ids",
        action_dim=3,
        pose_dim=3,
        trunk_channels=(4, 4, 4),
        trunk_kernel_sizes=(5, 5, 3),
        trunk_strides=(2, 2, 1),
    )
    ids.load_part(str(nn_ckpt))
    for key, value in ids.net.trunk.state_dict().items():
        assert torch.equal(value, nn_state[f"net.trunk.{key}"])
    other = IntentionPolicy(
        objective="ids",
        action_dim=3,
        pose_dim=3,
        trunk_channels=(8, 8, 8),
        trunk_kernel_sizes=(5, 5, 3),
        trunk_strides=(2, 2, 1),
    )
    with pytest.raises(ValueError, match="init_trunk_from.*does not match"):
        other.load_part(str(nn_ckpt))
