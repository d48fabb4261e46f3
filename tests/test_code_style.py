"""The tree passes the linter and the formatter configured in pyproject.toml ([tool.ruff])."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "command",
    [["check", "."], ["format", "--check", "."]],
    ids=["lint", "format"],
)
def test_ruff_passes(command):
    done = subprocess.run(
        [sys.executable, "-m", "ruff", *command], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, (
        f"`ruff {' '.join(command)}` failed (fix with `.venv/bin/ruff check --fix .` and "
        f"`.venv/bin/ruff format .`):\n{done.stdout}{done.stderr}"
    )
