"""Object discovery scores of slot masks against ground-truth segmentations (as OP3 and IODINE
report them).

* :func:`adjusted_rand_index` -- the adjusted Rand index (Hubert & Arabie 1985) between two
  labellings of the same pixels, per image, from their contingency table: 1 for the same
  partition up to a renaming of labels, about 0 for chance, negative below chance.
* :func:`foreground_ari` -- the ARI over the pixels whose true label is not the background, the
  score object-centric models are compared on (a model is not asked to split the table).
* :func:`mask_entropy` -- the mean per-pixel entropy of the slot assignment, in nats: log K for
  flat masks, 0 for one slot per pixel.
* :func:`best_slot_iou` -- for each ground-truth segment, the intersection over union of the slot
  that covers it best (averaged over segments, the unweighted mean segmentation covering that
  GENESIS reports): which parts of the scene have a slot of their own, where one ARI averages
  over them.
* :func:`share_in_background_slot`, :func:`background_slot_weight` -- how much of each part
  the table's slot has swallowed, and how much of the plain table other slots' masks cover.
"""

from __future__ import annotations

import torch


def adjusted_rand_index(
    true_labels: torch.Tensor, pred_labels: torch.Tensor, valid: torch.Tensor | None = None
) -> torch.Tensor:
    """ARI per row of ``true_labels``, ``pred_labels`` ``[B, P]`` (integer labels), counting only
    the pixels where ``valid [B, P]`` is true. A row with fewer than two valid pixels, or where
    both labellings put every pixel in one cluster, scores 1 (the partitions agree); NaN is never
    returned."""
    if true_labels.shape != pred_labels.shape or true_labels.ndim != 2:
        raise ValueError(
            f"expected labels [B, P] of one shape, got {tuple(true_labels.shape)} and "
            f"{tuple(pred_labels.shape)}"
        )
    valid = torch.ones_like(true_labels, dtype=torch.bool) if valid is None else valid
    true_ids = torch.unique(true_labels, return_inverse=True)[1]
    pred_ids = torch.unique(pred_labels, return_inverse=True)[1]
    n_true, n_pred = int(true_ids.max()) + 1, int(pred_ids.max()) + 1
    b = true_labels.shape[0]
    cell = true_ids * n_pred + pred_ids
    table = torch.zeros(b, n_true * n_pred, dtype=torch.float64, device=true_labels.device)
    table.scatter_add_(1, cell, valid.to(torch.float64))
    table = table.reshape(b, n_true, n_pred)

    def pairs(x: torch.Tensor) -> torch.Tensor:
        return x * (x - 1) / 2

    n = table.sum((1, 2))
    index = pairs(table).sum((1, 2))
    rows, cols = pairs(table.sum(2)).sum(1), pairs(table.sum(1)).sum(1)
    expected = rows * cols / pairs(n).clamp(min=1)
    maximum = (rows + cols) / 2
    denominator = maximum - expected
    ari = (index - expected) / torch.where(
        denominator == 0, torch.ones_like(denominator), denominator
    )
    return torch.where(denominator == 0, torch.ones_like(ari), ari).float()


def check_labels_and_masks(true_labels: torch.Tensor, masks: torch.Tensor) -> None:
    """Refuse masks that are not ``[B, K, H, W]`` over labels ``[B, H, W]``, naming both shapes."""
    if masks.ndim != 4 or true_labels.shape != (masks.shape[0], *masks.shape[2:]):
        raise ValueError(
            f"expected masks [B, K, H, W] and labels [B, H, W], got {tuple(masks.shape)} "
            f"and {tuple(true_labels.shape)}"
        )


def foreground_ari(
    true_labels: torch.Tensor, masks: torch.Tensor, background: int = 0
) -> torch.Tensor:
    """Foreground ARI per image: ``true_labels [B, H, W]`` (``background`` for the scene, one id
    per object), ``masks [B, K, H, W]`` slot masks (probabilities or logits; each pixel goes to
    its arg-max slot)."""
    check_labels_and_masks(true_labels, masks)
    predicted = masks.argmax(1)
    flat_true, flat_pred = true_labels.flatten(1), predicted.flatten(1)
    return adjusted_rand_index(flat_true, flat_pred, valid=flat_true != background)


def mask_entropy(masks: torch.Tensor) -> torch.Tensor:
    """Mean per-pixel entropy (nats) of slot masks ``[B, K, H, W]`` that sum to 1 over K."""
    p = masks.clamp(min=1e-12)
    return -(p * p.log()).sum(1).mean((1, 2))


def best_slot_iou(
    true_labels: torch.Tensor, masks: torch.Tensor, labels: list[int] | tuple[int, ...]
) -> torch.Tensor:
    """Best IoU per ground-truth segment: ``[B, len(labels)]``, entry ``(b, j)`` the largest
    intersection over union, over slots, between the pixels of label ``labels[j]`` in
    ``true_labels [B, H, W]`` and the pixels whose arg-max slot of ``masks [B, K, H, W]`` is that
    slot; NaN where image ``b`` has no pixel of that label (average with ``nanmean``)."""
    check_labels_and_masks(true_labels, masks)
    k = masks.shape[1]
    slot = torch.nn.functional.one_hot(masks.argmax(1).flatten(1), k).bool()  # [B, P, K]
    out = []
    for label in labels:
        segment = (true_labels.flatten(1) == label).unsqueeze(-1)  # [B, P, 1]
        inter = (segment & slot).sum(1).float()
        union = (segment | slot).sum(1).float()
        iou = (inter / union.clamp(min=1)).amax(1)
        out.append(torch.where(segment.any(1).squeeze(-1), iou, torch.full_like(iou, torch.nan)))
    return torch.stack(out, 1)


def foreground_segment_iou(
    true_labels: torch.Tensor, masks: torch.Tensor, background: int = 0
) -> torch.Tensor:
    """:func:`best_slot_iou` of every foreground segment present, flattened over images: one value
    per (image, segment) pair, in no particular order (its mean is the mean best overlap of the
    foreground; the fraction >= 0.5 is the share of segments a slot has taken)."""
    labels = [int(v) for v in torch.unique(true_labels) if int(v) != background]
    if not labels:
        return torch.zeros(0, device=masks.device)
    iou = best_slot_iou(true_labels, masks, labels).flatten()
    return iou[~iou.isnan()]


def share_in_background_slot(
    true_labels: torch.Tensor,
    masks: torch.Tensor,
    labels: list[int] | tuple[int, ...],
    background: int = 0,
) -> torch.Tensor:
    """Per image and label, the share of the label's pixels whose arg-max slot is the
    background's slot (the slot holding most of the image's ``background`` pixels): ``[B,
    len(labels)]``, NaN where image ``b`` has no pixel of that label (or no background). 1 means
    the segment is drawn into the background, as a slot model that has not discovered it does."""
    check_labels_and_masks(true_labels, masks)
    slot = masks.argmax(1).flatten(1)  # [B, P]
    flat = true_labels.flatten(1)
    in_background = slot == background_slot(true_labels, masks, background).unsqueeze(1)
    has_background = (flat == background).any(1)
    out = []
    for label in labels:
        segment = flat == label
        pixels = segment.sum(1)
        share = (segment & in_background).sum(1).float() / pixels.clamp(min=1)
        present = (pixels > 0) & has_background
        out.append(torch.where(present, share, torch.full_like(share, torch.nan)))
    return torch.stack(out, 1)


def background_slot(
    true_labels: torch.Tensor, masks: torch.Tensor, background: int = 0
) -> torch.Tensor:
    """Per image, the index of the background's slot: the slot that is the arg-max of most of
    the image's ``background`` pixels (``[B]``; slot 0 for an image without background)."""
    check_labels_and_masks(true_labels, masks)
    slot = masks.argmax(1).flatten(1)
    counts = torch.nn.functional.one_hot(slot, masks.shape[1])
    counts = counts * (true_labels.flatten(1) == background).unsqueeze(-1)
    return counts.sum(1).argmax(1)


def background_edge(true_labels: torch.Tensor, background: int = 0) -> torch.Tensor:
    """The ``background`` pixels with a foreground pixel among their 8 neighbours (``[B, H, W]``,
    bool): where a slot's blurred outline of a part spills onto the table. The other background
    pixels are the plain background."""
    foreground = (true_labels != background).float().unsqueeze(1)
    near = torch.nn.functional.max_pool2d(foreground, 3, stride=1, padding=1)[:, 0] > 0
    return near & (true_labels == background)


def background_slot_weight(
    true_labels: torch.Tensor, masks: torch.Tensor, background: int = 0
) -> torch.Tensor:
    """Per image, the mean mask weight of the background's slot (:func:`background_slot`) on the
    plain background (background pixels not on :func:`background_edge`): 1 when the table's slot
    alone covers the plain table, less when other slots' masks leak over it, each such pixel
    then paying about -log of this weight in NLL. ``masks [B, K, H, W]`` are the slots' mixing
    weights (summing to 1 over K); NaN for an image without plain background."""
    check_labels_and_masks(true_labels, masks)
    plain = (true_labels == background) & ~background_edge(true_labels, background)
    slot = background_slot(true_labels, masks, background)
    weight = masks[torch.arange(masks.shape[0]), slot]  # [B, H, W]
    total = (weight * plain).flatten(1).sum(1)
    count = plain.flatten(1).sum(1)
    return torch.where(count > 0, total / count.clamp(min=1), torch.full_like(total, torch.nan))
