"""scripts/colour_ceiling.py: the blend of an edge pixel and the nearest-colour segmentation's
foreground ARI on a hand-made frame."""

import sys
from pathlib import Path

import numpy as np
import pytest

from datamodules.sims.push_scene import PUSHER_LABEL

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import colour_ceiling  # noqa: E402

TABLE, RED, BLACK = np.full(3, 0.6), np.array([0.9, 0.1, 0.1]), np.full(3, 0.05)


def hand_made_frame():
    """A 3 x 3 red object (label 1) whose corner pixel shows 25 % red, 75 % table, and a
    2-pixel black pusher, on a grey table."""
    img = np.tile(TABLE, (6, 6, 1))
    labels = np.zeros((6, 6), dtype=np.uint8)
    img[1:4, 1:4], labels[1:4, 1:4] = RED, 1
    img[1, 1] = 0.25 * RED + 0.75 * TABLE
    img[5, 4:6], labels[5, 4:6] = BLACK, PUSHER_LABEL
    return img, labels


def test_an_edge_blend_scores_its_share_and_is_given_to_the_table():
    img, labels = hand_made_frame()
    alphas, ari = colour_ceiling.frame_scores(img, labels)
    # the object's own colour is its one interior pixel's, red: the corner lies 1/4 of the way
    assert sorted(alphas["objects"].round(6)) == pytest.approx([0.25] + [1.0] * 8)
    # the pusher has no interior pixel: its own colour is its pixel farthest from the table
    assert alphas["pusher"] == pytest.approx([1.0, 1.0])
    # nearest colour: the corner goes to the table; 11 foreground pixels, contingency
    # object {object: 8, table: 1}, pusher {pusher: 2}
    index, rows, cols, pairs = 28 + 1, 36 + 1, 28 + 1, 55
    expected = rows * cols / pairs
    assert ari == pytest.approx((index - expected) / ((rows + cols) / 2 - expected), abs=1e-6)
    assert ari < 0.71


def test_the_command_reports_each_file_and_refuses_one_without_masks(tmp_path, capsys):
    from datamodules.formats.towel_pick_h5 import write_towel_pick

    img, labels = hand_made_frame()
    frames = np.broadcast_to((img * 255).round().astype(np.uint8), (2, 3, 6, 6, 3)).copy()
    split = {
        "imgs": frames,
        "actions": np.zeros((2, 3, 4), np.float32),
        "masks": np.broadcast_to(labels, (2, 3, 6, 6)).copy(),
    }
    write_towel_pick(tmp_path / "v.h5", {"train": split, "test": split})
    colour_ceiling.main([str(tmp_path / "v.h5")])
    out = capsys.readouterr().out
    assert "6 frames" in out and "alpha < 0.5: 11.1%" in out and "fg-ARI 0.70" in out
    no_masks = {k: v for k, v in split.items() if k != "masks"}
    write_towel_pick(tmp_path / "bare.h5", {"train": no_masks, "test": no_masks})
    with pytest.raises(SystemExit, match="bare.h5: no 'masks'"):
        colour_ceiling.main([str(tmp_path / "bare.h5")])
