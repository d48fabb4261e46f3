"""scripts/background_slot_probe.py: the paired within-frame difference on hand-made draws, and a
run on a probe state that writes its row and reads back, refusing bad arguments."""

import json
import math
import sys
from pathlib import Path

import pytest
import torch

from datamodules.sims.push_scene import PUSHER_LABEL

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import background_slot_probe  # noqa: E402
from test_discovery_probe import restore_tracking_uri, run_probe, video  # noqa: E402, F401


def test_paired_difference_by_hand():
    # 3 draws x 4 frames: frame 0 has both outcomes (slot 1 in draws 0, 1), frame 1 only slot 1,
    # frame 2 both (slot 1 in draw 2), frame 3 both but a NaN value
    in_first = torch.tensor(
        [[True, True, False, True], [True, True, False, False], [False, True, True, True]]
    )
    values = torch.tensor(
        [[0.4, 0.9, 0.1, 0.5], [0.2, 0.9, 0.3, float("nan")], [0.0, 0.9, 0.8, 0.1]]
    )
    out = background_slot_probe.paired_difference(in_first, values)
    # frame 0: mean(0.4, 0.2) - 0.0 = 0.3; frame 2: 0.8 - mean(0.1, 0.3) = 0.6
    assert out["frames"] == 2
    assert out["difference"] == pytest.approx(0.45)
    assert 0.0 < out["p"] < 1.0


def test_paired_difference_without_pairs_is_nan():
    out = background_slot_probe.paired_difference(torch.ones(3, 2, dtype=bool), torch.rand(3, 2))
    assert out["frames"] == 0 and math.isnan(out["difference"]) and math.isnan(out["p"])


@pytest.fixture
def state(monkeypatch, tmp_path) -> Path:
    """A probe state after 4 steps (3 slots, per pixel) on frames whose square is the gripper."""
    path = tmp_path / "probe.pt"
    file = video(tmp_path / "v.h5", masks=True, label=PUSHER_LABEL)
    extra = ["--iterations", "2", "--mixture", "pixel", "--weight-init", "pytorch"]
    run_probe(monkeypatch, tmp_path, file, *extra, "--resume", str(path))
    return path


def run(monkeypatch, *argv: str) -> None:
    monkeypatch.setattr(sys, "argv", ["background_slot_probe.py", *argv])
    background_slot_probe.main()


def test_a_state_gives_its_row(state, monkeypatch, tmp_path, capsys):
    out = tmp_path / "rows.json"
    run(monkeypatch, str(state), "--eval-frames", "6", "--draws", "3", "--out", str(out))
    (row,) = json.loads(out.read_text())
    assert row["step"] == 4 and row["draws"] == 3
    assert row["table_in_slot_1"] * 18 == pytest.approx(round(row["table_in_slot_1"] * 18))
    assert 0.0 <= row["gripper_share_in_table_slot"] <= 1.0  # every frame has the gripper
    assert 0 <= row["paired_frames"] <= 6
    assert "| probe | 4 |" in capsys.readouterr().out


def test_bad_arguments_are_refused(state, monkeypatch, tmp_path):
    with pytest.raises(SystemExit, match="--draws 1: at least 2"):
        run(monkeypatch, str(state), "--draws", "1")
    with pytest.raises(SystemExit, match="no such state file"):
        run(monkeypatch, str(tmp_path / "missing.pt"))
