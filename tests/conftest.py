import os
import subprocess
import sys
from pathlib import Path

import pytest

if os.environ.get("PYTEST_XDIST_WORKER"):
    # Each of the suite's workers (pytest-xdist, one a core) and the CLI runs it starts use one
    # thread: the models here are tiny, and threads contending for the same cores slow them down.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
GOAL = REPO / "configs" / "isnn" / "goal"

# An object-centric SSM small enough to build and run in milliseconds (K = 3, D = 8, 16 x 16).
SMALL_SSM = dict(
    slots=3,
    latent_dim=8,
    image_size=16,
    decoder_channels=8,
    refinement_channels=8,
    hidden=16,
    geco_target=[[0, -500.0]],
)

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


def pytest_collection_modifyitems(items):
    """Modules with end-to-end runs first, most of them first: the suite's workers (``-n auto
    --dist loadscope``, a module to a worker) then start on the long modules, and the quick ones
    fill in at the end instead of one long module running alone."""
    slow = {}
    for item in items:
        slow[item.module] = slow.get(item.module, 0) + (item.get_closest_marker("slow") is not None)
    order = {module: i for i, module in enumerate(slow)}
    items.sort(key=lambda item: (-slow[item.module], order[item.module]))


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
    return checked(proc, args, check)


def checked(
    proc: subprocess.CompletedProcess, args: list[str], check: bool
) -> subprocess.CompletedProcess:
    """``proc``, or an AssertionError with the ends of its output when ``check`` and it failed."""
    if check and proc.returncode != 0:
        raise AssertionError(
            f"intentlab {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
        )
    return proc


def run_here(args: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    """``intentlab ARGS`` in this process: the code path of ``run_cli`` without the 10-12 s a fresh
    interpreter spends importing Lightning. For runs whose own process is not what a test is
    about (no signal, no kill, no second runner); their children, a sweep's, are still processes.
    Returns what ``run_cli`` returns: the exit code, and what went to stdout and stderr (an
    uncaught error's traceback included, as a process would print it). Python warnings go to
    pytest's own record here, not to stderr: check them with ``pytest.warns``."""
    import contextlib
    import io
    import traceback

    from intentlab.commands import main

    out, err, code = io.StringIO(), io.StringIO(), 0
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main(list(args))
            except SystemExit as stop:
                if isinstance(stop.code, str):  # what the interpreter prints for SystemExit(msg)
                    print(stop.code, file=sys.stderr)
                code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        os.chdir(previous)
    proc = subprocess.CompletedProcess(["intentlab", *args], code, out.getvalue(), err.getvalue())
    return checked(proc, args, check)
