import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GOAL = REPO / "configs" / "isnn" / "goal"

# A tiny Predict-the-Goal scale: seconds per run.
TINY_GOAL = [
    "--data.init_args.num_train",
    "128",
    "--data.init_args.num_val",
    "32",
    "--data.init_args.num_test",
    "32",
    "--data.init_args.image_size",
    "16",
    "--data.init_args.batch_size",
    "32",
    "--data.init_args.cache_dir",
    "data",
    "--trainer.max_epochs",
    "1",
    "--trainer.enable_progress_bar",
    "false",
    "--trainer.enable_model_summary",
    "false",
]


def goal_configs(method: str) -> list[str]:
    return ["--config", str(GOAL / "base.yaml"), "--config", str(GOAL / f"{method}.yaml")]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """Run in an empty folder with its own MLflow store."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlruns/mlflow.db")
    return tmp_path


def default_sigint() -> None:
    """``preexec_fn`` for a child that a test interrupts with SIGINT (Ctrl-C): a shell that starts
    the suite in the background leaves SIGINT ignored, which Python would inherit, and then never
    raise KeyboardInterrupt."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_cli(
    args: list[str], cwd: Path, check: bool = True, env: dict | None = None
) -> subprocess.CompletedProcess:
    full_env = {**os.environ, **(env or {})}
    proc = subprocess.run(
        [sys.executable, "-m", "intentlab", *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"intentlab {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        )
    return proc
