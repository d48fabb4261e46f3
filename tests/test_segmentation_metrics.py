"""Object discovery scores on hand-made labellings with known values."""

import math

import pytest
import torch

from lightning_modules.metrics.segmentation import (
    adjusted_rand_index,
    background_edge,
    background_slot_weight,
    best_slot_iou,
    foreground_ari,
    foreground_segment_iou,
    mask_entropy,
    share_in_background_slot,
)


def test_ari_is_one_for_the_same_partition_under_renaming_and_matches_a_hand_computed_case():
    true = torch.tensor([[0, 0, 0, 1, 1, 1]])
    assert float(adjusted_rand_index(true, torch.tensor([[5, 5, 5, 2, 2, 2]]))) == pytest.approx(
        1.0
    )
    # contingency [[2, 1, 0], [0, 1, 2]]: index 2, rows 6, columns 3, C(6, 2) = 15
    # expected 6 * 3 / 15 = 1.2, max (6 + 3) / 2 = 4.5 -> (2 - 1.2) / (4.5 - 1.2) = 0.2424...
    ari = adjusted_rand_index(true, torch.tensor([[0, 0, 1, 1, 2, 2]]))
    assert float(ari) == pytest.approx(0.8 / 3.3, abs=1e-6)
    # every pixel in its own cluster against two halves: below the halves' agreement, exactly 0 here
    assert float(adjusted_rand_index(true, torch.arange(6)[None])) == pytest.approx(0.0, abs=1e-6)


def test_ari_per_row_and_with_a_validity_mask():
    true = torch.tensor([[0, 0, 1, 1], [0, 1, 0, 1]])
    pred = torch.tensor([[1, 1, 0, 0], [0, 0, 1, 1]])
    ari = adjusted_rand_index(true, pred)
    assert float(ari[0]) == pytest.approx(1.0)
    assert float(ari[1]) < 0  # crossed halves: below chance
    valid = torch.tensor([[True, True, True, True], [True, False, False, True]])
    # two pixels, two clusters, both split
    assert float(adjusted_rand_index(true, pred, valid)[1]) == pytest.approx(1.0)


def test_foreground_ari_ignores_how_the_background_is_split():
    labels = torch.zeros(1, 4, 4, dtype=torch.long)
    labels[0, :2, :2] = 1  # object 1, top left
    labels[0, 2:, 2:] = 2  # object 2, bottom right
    masks = torch.zeros(1, 3, 4, 4)
    masks[0, 0, :2, :2] = 1.0  # slot 0 = object 1
    masks[0, 1, 2:, 2:] = 1.0  # slot 1 = object 2
    masks[0, 2, :2, 2:] = 1.0  # slot 2 takes half the background ...
    masks[0, 0, 2:, :2] = 1.0  # ... slot 0 the other half
    assert float(foreground_ari(labels, masks)) == pytest.approx(1.0)
    merged = torch.zeros(1, 3, 4, 4)
    merged[0, 0] = 1.0  # one slot for everything: both objects in one cluster
    assert float(foreground_ari(labels, merged)) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="masks"):
        foreground_ari(labels, masks[0])


def test_mask_entropy_is_log_k_for_flat_masks_and_zero_for_one_slot_per_pixel():
    flat = torch.full((2, 4, 3, 3), 0.25)
    assert mask_entropy(flat).tolist() == pytest.approx([math.log(4)] * 2)
    hard = torch.zeros(1, 4, 3, 3)
    hard[:, 1] = 1.0
    assert float(mask_entropy(hard)) == pytest.approx(0.0, abs=1e-9)


def test_best_slot_iou_against_hand_counted_overlaps_and_nan_for_an_absent_segment():
    labels = torch.zeros(1, 4, 4, dtype=torch.long)
    labels[0, :2, :2] = 1  # object 1: 4 pixels, top left
    labels[0, 3, 3] = 9  # the pusher: 1 pixel
    masks = torch.zeros(1, 2, 4, 4)
    masks[0, 0] = 1.0  # slot 0: everything ...
    masks[0, 0, :2, :3] = 0.0
    masks[0, 1, :2, :3] = 1.0  # ... but the top-left 2 x 3 block, slot 1's
    iou = best_slot_iou(labels, masks, [1, 9, 2])
    # object 1: slot 1 covers 4 of its 4 pixels and 2 others -> 4 / 6; slot 0 none of it
    assert float(iou[0, 0]) == pytest.approx(4 / 6)
    # the pusher's one pixel in slot 0, which holds 10 pixels -> 1 / 10
    assert float(iou[0, 1]) == pytest.approx(1 / 10)
    assert math.isnan(float(iou[0, 2]))  # label 2 is not in the image
    with pytest.raises(ValueError, match="masks"):
        best_slot_iou(labels, masks[0], [1])


def test_foreground_segment_iou_lists_every_present_segment_once():
    labels = torch.zeros(2, 2, 2, dtype=torch.long)
    labels[0, 0, 0] = 3  # image 0: one pixel of segment 3
    labels[1, 1, :] = 5  # image 1: two pixels of segment 5
    masks = torch.zeros(2, 2, 2, 2)
    masks[:, 0] = 1.0  # slot 0 everywhere ...
    masks[1, 0, 1, :] = 0.0
    masks[1, 1, 1, :] = 1.0  # ... except image 1's bottom row: slot 1, exactly segment 5
    iou = sorted(foreground_segment_iou(labels, masks).tolist())
    assert iou == pytest.approx([1 / 4, 1.0])  # segment 3: 1 of slot 0's 4 pixels
    assert len(foreground_segment_iou(torch.zeros(1, 2, 2, dtype=torch.long), masks[:1])) == 0


def test_share_in_background_slot_against_hand_counts():
    labels = torch.zeros(2, 4, 4, dtype=torch.long)
    labels[:, :2, :2] = 1  # object 1: 4 pixels, top left, in both images
    labels[0, 3, 3] = 9  # the pusher: 1 pixel, image 0 only
    masks = torch.zeros(2, 2, 4, 4)
    # image 0: slot 0 everywhere but the top-left 2 x 3 block (slot 1): slot 0 is the background's
    masks[0, 0] = 1.0
    masks[0, 0, :2, :3] = 0.0
    masks[0, 1, :2, :3] = 1.0
    # image 1: slot 1 holds most of the background (11 of 12 pixels) and half the object
    masks[1, 1] = 1.0
    masks[1, 1, 0, :3] = 0.0
    masks[1, 0, 0, :3] = 1.0
    share = share_in_background_slot(labels, masks, [1, 9])
    assert float(share[0, 0]) == pytest.approx(0.0)  # object 1 all in slot 1
    assert float(share[0, 1]) == pytest.approx(1.0)  # the pusher's pixel in slot 0
    assert float(share[1, 0]) == pytest.approx(0.5)  # its bottom row in the background's slot
    assert math.isnan(float(share[1, 1]))  # no pusher in image 1
    with pytest.raises(ValueError, match="masks"):
        share_in_background_slot(labels, masks[0], [1])


def test_background_edge_is_the_eight_neighbours_of_the_foreground():
    labels = torch.zeros(1, 4, 4, dtype=torch.long)
    labels[0, 0, 0] = 3  # a corner pixel: three neighbours
    labels[0, 3, 3] = 9
    edge = background_edge(labels)
    expected = torch.zeros(1, 4, 4, dtype=torch.bool)
    expected[0, [0, 1, 1], [1, 0, 1]] = True
    expected[0, [2, 2, 3], [2, 3, 2]] = True
    assert torch.equal(edge, expected)  # never a foreground pixel itself


def test_background_slot_weight_on_the_plain_background_against_a_hand_count():
    labels = torch.zeros(2, 5, 5, dtype=torch.long)
    labels[0, 2, 2] = 1  # its 8 neighbours are the edge: 16 plain pixels remain
    labels[1] = 1  # no background at all
    masks = torch.zeros(2, 2, 5, 5)
    masks[:, 0] = 1.0
    masks[0, 0, 0, :] = 0.75  # the top row (5 plain pixels) shared with slot 1
    masks[0, 1, 0, :] = 0.25
    masks[0, 0, 1:4, 1:4] = 0.1  # the part and its edge mostly in slot 1: not counted
    masks[0, 1, 1:4, 1:4] = 0.9
    weight = background_slot_weight(labels, masks)
    assert float(weight[0]) == pytest.approx((5 * 0.75 + 11 * 1.0) / 16)
    assert math.isnan(float(weight[1]))
    # the background's slot is found by arg-max, whichever index it has
    swapped = background_slot_weight(labels, masks.flip(1))
    assert float(swapped[0]) == pytest.approx(float(weight[0]))
