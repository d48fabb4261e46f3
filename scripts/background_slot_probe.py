"""Does slot 1's smaller sigma pull the gripper into the table's slot?

The likelihood gives slot 1 a smaller standard deviation than the others (sigma_1 = 0.09 against
0.11, appendix B.2, after MONet and GENESIS, "to only use a single object slot for the
background"). A pixel that the slot drawing the table draws as well as the gripper's own slot
would scores log(0.11 / 0.09) = 0.20 nats a channel more when that slot is slot 1, which would
reward slot 1 for drawing the gripper with the table. The model is equivariant in the slots and
the first refinement step samples, so which slot takes the table varies from one draw of that noise
to the next on the same frame: a paired experiment.

For each discovery-probe state (``discovery_probe.py --resume`` file), discovery is run ``--draws``
times on the probe's held-out test frames; per frame and draw it records whether the table's slot
(the slot holding most table pixels) is slot 1 (index 0 in the code), the share of the gripper's
pixels drawn in it, and fg-ARI. Over the frames on which the table landed in slot 1 in some draws
and elsewhere in others, it reports the mean within-frame difference (slot 1 minus elsewhere) of
the gripper's share and of fg-ARI, with a one-sample t-test over those frames. This measures the
sigma's pull at inference under a model trained with it; a model trained with equal sigmas is
another experiment.

    .venv/bin/python scripts/background_slot_probe.py checkpoints/ocssm-probe/NAME.pt \\
        --draws 8 --out logs/background_slot.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from scipy import stats

from datamodules.formats.dataset_cache import atomic_write
from datamodules.sims.push_scene import PUSHER_LABEL
from lightning_modules.metrics.segmentation import (
    background_slot,
    foreground_ari,
    share_in_background_slot,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
import discovery_probe as probe  # noqa: E402
from inference_gap import (  # noqa: E402
    refuse_missing_states,
    saved_arguments,
    state_file_parser,
    trained_model,
)


def draw_outcomes(model, frames, labels, iterations: int, step: int, draws: int, batch: int = 32):
    """Per draw of discovery's noise and frame: whether the table's slot is slot 1 ([D, N] bool),
    the gripper's share of pixels in the table's slot ([D, N], NaN where a frame has no gripper)
    and fg-ARI ([D, N])."""
    in_first, shares, aris = [], [], []
    for draw in range(draws):
        torch.manual_seed(draw)
        masks = []
        for start in range(0, len(frames), batch):
            out = probe.discover(model, frames[start : start + batch], iterations, step)
            masks.append(out["mask_logprobs"].detach().exp()[:, :, 0])
        masks = torch.cat(masks)
        in_first.append(background_slot(labels, masks, 0) == 0)
        shares.append(share_in_background_slot(labels, masks, [PUSHER_LABEL])[:, 0])
        aris.append(foreground_ari(labels, masks))
    return torch.stack(in_first), torch.stack(shares), torch.stack(aris)


def paired_difference(in_first: torch.Tensor, values: torch.Tensor) -> dict[str, float]:
    """Within each frame, the mean of ``values`` [D, N] over the draws whose table was in slot 1
    minus the mean over the others, over the frames with both outcomes and no NaN; their mean,
    count and the one-sample t-test's p (NaN with fewer than 2 frames)."""
    differences = []
    for frame in range(values.shape[1]):
        first, value = in_first[:, frame], values[:, frame]
        if first.all() or not first.any() or value.isnan().any():
            continue
        differences.append((value[first].mean() - value[~first].mean()).item())
    if not differences:
        return {"difference": float("nan"), "frames": 0, "p": float("nan")}
    p = stats.ttest_1samp(differences, 0.0).pvalue if len(differences) > 1 else float("nan")
    return {"difference": sum(differences) / len(differences), "frames": len(differences), "p": p}


def state_row(path: Path, args: argparse.Namespace) -> dict:
    """One state's row: how often the table lands in slot 1 and the paired differences."""
    state = probe.read_probe_state(path, "STATE", ("step", "model", "args"))
    saved = saved_arguments(path, state)
    frames, labels = probe.held_out_frames(args.video or saved.video, args.eval_frames)
    model = trained_model(path, state, saved, frames.shape[-1])
    step = int(state["step"])
    in_first, shares, aris = draw_outcomes(
        model, frames, labels, saved.iterations, step, args.draws
    )
    share, ari = paired_difference(in_first, shares), paired_difference(in_first, aris)
    return {
        "state": str(path),
        "step": step,
        "draws": args.draws,
        "table_in_slot_1": in_first.float().mean().item(),
        "gripper_share_in_table_slot": shares.nanmean().item(),
        "fg_ari": aris.mean().item(),
        "paired_frames": share["frames"],
        "gripper_share_difference": share["difference"],
        "gripper_share_p": share["p"],
        "fg_ari_difference": ari["difference"],
        "fg_ari_p": ari["p"],
    }


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| state | step | table in slot 1 | gripper in table's slot | fg-ARI | paired frames "
        "| gripper share, slot 1 - other (p) | fg-ARI, slot 1 - other (p) |",
        "|" + "---|" * 8,
    ]
    for r in rows:
        lines.append(
            f"| {Path(r['state']).stem} | {r['step']} | {r['table_in_slot_1']:.2f} "
            f"| {r['gripper_share_in_table_slot']:.3f} | {r['fg_ari']:.3f} | {r['paired_frames']} "
            f"| {r['gripper_share_difference']:+.3f} ({r['gripper_share_p']:.2g}) "
            f"| {r['fg_ari_difference']:+.3f} ({r['fg_ari_p']:.2g}) |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = state_file_parser(__doc__.split("\n\n")[0])
    parser.add_argument("--draws", type=int, default=8, help="draws of discovery's noise a frame")
    args = parser.parse_args()
    if args.eval_frames < 1:
        raise SystemExit(f"--eval-frames {args.eval_frames}: at least 1")
    if args.draws < 2:
        raise SystemExit(f"--draws {args.draws}: at least 2, to compare draws of one frame")
    refuse_missing_states(args.states)
    rows = [state_row(path, args) for path in args.states]
    print(table(rows), flush=True)
    if args.out is not None:
        atomic_write(args.out, lambda f: json.dump(rows, f, indent=1), mode="w")


if __name__ == "__main__":
    main()
