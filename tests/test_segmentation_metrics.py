"""Object discovery scores on hand-made labellings with known values."""

import math

import pytest
import torch

from lightning_modules.metrics.segmentation import adjusted_rand_index, foreground_ari, mask_entropy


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
