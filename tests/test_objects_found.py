"""scripts/objects_found.py: each object segment named by shape and palette colour (a darkened
colour still named), its best-slot IoU under hand-made masks, the groups' counts, IoUs and found
shares by hand, and a probe state's rows written and read back."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from datamodules.sims.push_scene import SIMPLE_PALETTE, SLOT_NAMES

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import objects_found  # noqa: E402
from test_discovery_probe import restore_tracking_uri, run_probe, video  # noqa: E402, F401

GREY = 0.6


def hand_made():
    """Two 6 x 6 frames on a grey table: frame 0 a 2 x 2 object of palette colour 0 (label 1) and
    a 1 x 3 bar of colour 4 at 60 % brightness (label 5); frame 1 only the 2 x 2 object, now of
    colour 3 (label 1). Masks of 2 slots: slot 1 holds frame 0's square, one of its bar's three
    pixels and one table pixel, and in frame 1 one pixel of the square."""
    frames = torch.full((2, 3, 6, 6), GREY, dtype=torch.float64)
    labels = torch.zeros(2, 6, 6, dtype=torch.int64)
    frames[0, :, 0:2, 0:2] = torch.tensor(SIMPLE_PALETTE[0])[:, None, None]
    labels[0, 0:2, 0:2] = 1
    frames[0, :, 4, 1:4] = 0.6 * torch.tensor(SIMPLE_PALETTE[4])[:, None]
    labels[0, 4, 1:4] = 5
    frames[1, :, 2:4, 2:4] = torch.tensor(SIMPLE_PALETTE[3])[:, None, None]
    labels[1, 2:4, 2:4] = 1
    masks = torch.zeros(2, 2, 6, 6)
    masks[:, 0] = 1.0
    masks[0, :, 0:2, 0:2] = torch.tensor([0.0, 1.0])[:, None, None]
    masks[0, :, 4, 1:2] = torch.tensor([0.0, 1.0])[:, None]  # one of the bar's 3 pixels
    masks[0, :, 5, 1] = torch.tensor([0.0, 1.0])  # and a table pixel
    masks[1, :, 2, 2] = torch.tensor([0.0, 1.0])
    return frames.float(), labels, masks


def test_segments_are_named_by_shape_and_colour_and_scored():
    frames, labels, masks = hand_made()
    rows = objects_found.object_segments(frames, labels, SIMPLE_PALETTE)
    assert [(r["frame"], r["shape"], r["colour"], r["pixels"]) for r in rows] == [
        (0, SLOT_NAMES[0], 0, 4),
        (0, SLOT_NAMES[4], 4, 3),  # named though drawn at 60 % brightness
        (1, SLOT_NAMES[0], 3, 4),
    ]
    rows = objects_found.with_ious(
        rows, labels, {"sample": masks, "colours": objects_found.colour_masks(frames, labels)}
    )
    # every pixel shows its segment's own colour: the nearest-colour segmentation is exact
    assert [r["iou_colours"] for r in rows] == [1.0, 1.0, 1.0]
    # slot 1 of frame 0 = {4 square, 1 bar, 1 table pixels}: square 4 / 6; bar 1 / 8 (slot 0
    # holds its other 2 among 30: 2 / 31); frame 1's square: slot 1 its one pixel alone, 1 / 4
    # (slot 0 holds 3 of its 4 among 35: 3 / 36)
    assert [r["iou_sample"] for r in rows] == pytest.approx([4 / 6, 1 / 8, 1 / 4])
    by_shape = objects_found.grouped(rows, "shape", "sample")
    expected = {"count": 2, "iou": (4 / 6 + 1 / 4) / 2, "found": 0.5}
    assert by_shape[SLOT_NAMES[0]] == pytest.approx(expected)
    assert by_shape[SLOT_NAMES[4]] == pytest.approx({"count": 1, "iou": 0.125, "found": 0.0})
    by_colour = objects_found.grouped(rows, "colour", "sample")
    assert list(by_colour) == [0, 3, 4]
    assert objects_found.colour_name(0, SIMPLE_PALETTE) == "#e61a1a"


def test_a_state_is_scored_and_its_rows_written_and_read_back(monkeypatch, tmp_path, capsys):
    state = tmp_path / "probe.pt"
    file = video(tmp_path / "v.h5", masks=True)
    run_probe(monkeypatch, tmp_path, file, "--iterations", "2", "--resume", str(state))
    out = tmp_path / "found.json"
    objects_found.main([str(state), "--eval-frames", "4", "--out", str(out)])
    rows = json.loads(out.read_text())
    # the tiny video's one red square (label 1) in each of the 4 held-out frames
    assert [(r["shape"], r["colour"], r["pixels"]) for r in rows] == [(SLOT_NAMES[0], 0, 25)] * 4
    assert all(r["iou_colours"] == 1.0 for r in rows)  # a flat red square on flat grey
    assert all(
        r["step"] == 4 and 0 <= r["iou_sample"] <= 1 and 0 <= r["iou_means"] <= 1 for r in rows
    )
    assert "4 object segments" in capsys.readouterr().out
    # with the means optimised: one more IoU a segment and one more column, the rest unchanged
    objects_found.main(
        [str(state), "--eval-frames", "4", "--optimise-steps", "3", "--out", str(out)]
    )
    optimised = json.loads(out.read_text())
    assert [{k: v for k, v in r.items() if k != "iou_optimised"} for r in optimised] == rows
    assert all(0 <= r["iou_optimised"] <= 1 for r in optimised)
    assert "IoU optimised" in capsys.readouterr().out


def test_missing_states_and_bad_counts_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="no such state file"):
        objects_found.main([str(tmp_path / "missing.pt")])
    with pytest.raises(SystemExit, match="--eval-frames 0"):
        objects_found.main([str(tmp_path / "missing.pt"), "--eval-frames", "0"])
    with pytest.raises(SystemExit, match="--optimise-steps -1"):
        objects_found.main([str(tmp_path / "missing.pt"), "--optimise-steps", "-1"])


def test_colour_index_ignores_brightness():
    for index, colour in enumerate(SIMPLE_PALETTE):
        assert objects_found.colour_index(0.4 * np.asarray(colour), SIMPLE_PALETTE) == index


def test_a_blended_edge_pixel_costs_the_colours_iou():
    """A pixel labelled as the square but showing 80 % table goes to the table: IoU 3 / 4."""
    frames, labels, _ = hand_made()
    frames[1, :, 2, 2] = 0.8 * GREY + 0.2 * torch.tensor(SIMPLE_PALETTE[3]).float()
    masks = objects_found.colour_masks(frames, labels)
    rows = objects_found.object_segments(frames, labels, SIMPLE_PALETTE)
    rows = objects_found.with_ious(rows, labels, {"colours": masks})
    assert [r["iou_colours"] for r in rows] == pytest.approx([1.0, 1.0, 3 / 4])


def test_a_bar_along_x_and_a_diagonal_bar_have_their_angles_and_a_square_none():
    bar = np.zeros((6, 6), bool)
    bar[4, 1:4] = True  # 3 pixels along x: variance across it 0
    angle, elongation = objects_found.axes(bar)
    assert angle == pytest.approx(0.0, abs=1e-6) and elongation > 1e3
    diagonal = np.eye(4, dtype=bool)  # (0, 0) .. (3, 3): y grows with x in image rows
    angle, elongation = objects_found.axes(diagonal)
    assert angle == pytest.approx(45.0) and elongation > 1e3
    square = np.zeros((6, 6), bool)
    square[1:3, 1:3] = True
    assert objects_found.axes(square)[1] == pytest.approx(1.0)
    # a 3 x 2 block: variances 4 / 5 along x (-1, 0, 1 twice) and 1.5 / 5 across (+-0.5)
    block = np.zeros((6, 6), bool)
    block[1:3, 1:4] = True
    angle, elongation = objects_found.axes(block)
    assert angle == pytest.approx(0.0, abs=1e-6) and elongation == pytest.approx(np.sqrt(0.8 / 0.3))


def test_elongation_bands_sort_in_order():
    bands = [objects_found.elongation_band(e) for e in (1.0, 1.49, 1.5, 2.49, 2.5, 1e6)]
    assert bands == ["1.0-1.5", "1.0-1.5", "1.5-2.5", "1.5-2.5", "2.5-inf", "2.5-inf"]
    assert sorted(set(bands)) == ["1.0-1.5", "1.5-2.5", "2.5-inf"]
