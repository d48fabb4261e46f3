"""scripts/discovery_probe.py: trains discovery on frames of a towel_pick file with masks, logs
fg-ARI / mask entropy / NLL / KL and a slot figure per evaluation as one MLflow run, and refuses a
file without ground-truth masks naming it."""

import sys
from pathlib import Path

import mlflow
import numpy as np
import pytest

from datamodules.formats.towel_pick_h5 import write_towel_pick

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import discovery_probe  # noqa: E402


@pytest.fixture(autouse=True)
def restore_tracking_uri():
    """The probe sets MLflow's process-wide tracking URI; later tests get theirs back."""
    previous = mlflow.get_tracking_uri()
    yield
    mlflow.set_tracking_uri(previous)


def video(path: Path, masks: bool) -> Path:
    rng = np.random.default_rng(0)
    splits = {}
    for split, episodes in (("train", 3), ("test", 2)):
        imgs = np.full((4, episodes, 16, 16, 3), 200, dtype=np.uint8)
        labels = np.zeros((4, episodes, 16, 16), dtype=np.uint8)
        for t in range(4):
            for e in range(episodes):
                y, x = rng.integers(0, 10, 2)
                imgs[t, e, y : y + 5, x : x + 5] = (255, 0, 0)
                labels[t, e, y : y + 5, x : x + 5] = 1
        splits[split] = {"imgs": imgs, "actions": np.zeros((4, episodes, 4), np.float32)}
        if masks:
            splits[split]["masks"] = labels
    write_towel_pick(path, splits)
    return path


def run_probe(monkeypatch, tmp_path, file: Path, *extra: str) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    argv = ["discovery_probe.py", "--video", str(file), "--steps", "4", "--eval-every", "2"]
    argv += ["--batch", "2", "--slots", "3", "--latent-dim", "4", "--eval-frames", "6"]
    argv += ["--hidden", "8", "--decoder-channels", "4", "--refinement-channels", "4", *extra]
    monkeypatch.setattr(sys, "argv", argv)
    discovery_probe.main()


def test_probe_logs_segmentation_metrics_and_figures(monkeypatch, tmp_path):
    figure = tmp_path / "slots.png"
    run_probe(monkeypatch, tmp_path, video(tmp_path / "v.h5", masks=True), "--figure", str(figure))
    client = mlflow.tracking.MlflowClient(f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    (run,) = mlflow.search_runs(experiment_names=["ocssm-discovery-probe"], output_format="list")
    assert run.info.status == "FINISHED"
    history = client.get_metric_history(run.info.run_id, "fg_ari")
    assert [m.step for m in history] == [2, 4]
    assert all(-1.0 <= m.value <= 1.0 for m in history)
    entropy = client.get_metric_history(run.info.run_id, "mask_entropy")[-1].value
    assert 0.0 <= entropy <= np.log(3) + 1e-6
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert artifacts == {"slots_step000002.png", "slots_step000004.png"}
    assert figure.stat().st_size > 0
    assert run.data.params["slots"] == "3"


def test_probe_refuses_a_file_without_masks(monkeypatch, tmp_path):
    file = video(tmp_path / "nomasks.h5", masks=False)
    with pytest.raises(SystemExit, match="nomasks.h5.*masks"):
        run_probe(monkeypatch, tmp_path, file)
