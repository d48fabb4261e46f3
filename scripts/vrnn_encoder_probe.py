"""Does each frame reach a trained conditional VRNN? Its encoder, layer by layer, on test clips.

For each checkpoint, on the first test batch of the data it was trained on (the checkpoint's own
data settings), frame 1 of every clip after frame 0 has been filtered:

- per ELU of the encoder (appendix A.1's component encoder): the activations' standard deviation
  over the clips (mean over units and pixels) and the share of values in ELU's saturation
  (below -0.99, where the gradient exp(x) is under 0.01);
- the encoder's features, the LSTM state and the decoded frame: their spread over the clips;
  the decoded frame's mean absolute error to the frame;
- the decoder's mean absolute change when its input is shuffled over the clips and perturbed
  (N(0, 3^2)): whether the decoder itself still responds.

A spread of about 0 at the features with a decoder that still responds is the dead-encoder
collapse: no frame reaches the posterior or the LSTM, and the model draws one frame for all.

    MUJOCO_GL=egl .venv/bin/python scripts/vrnn_encoder_probe.py \\
        checkpoints/ocssm-table1-cpu-16px-pixel/vrnn-seed*/last.ckpt
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from datamodules.video import VideoDataModule  # noqa: E402
from lightning_modules.checkpoint_file import read_checkpoint, saved_init_args  # noqa: E402
from lightning_modules.conditional_vrnn import ConditionalVRNN  # noqa: E402


def spread(x: torch.Tensor) -> float:
    """Standard deviation over the clips (dim 0), mean over everything else."""
    return x.std(dim=0).mean().item()


@torch.no_grad()
def probe(path: Path, clips: int) -> dict:
    """The probe's numbers for one checkpoint (see the module's docstring), printed as well."""
    checkpoint = read_checkpoint(path)
    model = ConditionalVRNN(**saved_init_args(checkpoint, "hyper_parameters", path))
    model.load_state_dict(checkpoint["state_dict"])
    model.eval()
    data = VideoDataModule(**saved_init_args(checkpoint, "datamodule_hyper_parameters", path))
    data.prepare_data()
    data.setup("test")
    batch = next(iter(data.test_dataloader()))
    images, actions = batch["image"][:clips], batch["action"][:clips]
    if images.shape[0] < 2:
        raise SystemExit(f"{path}: a spread over clips needs 2 or more; the batch has 1")
    torch.manual_seed(0)
    _, _, _, state, _ = model.filter(images, actions, 1)
    frame = images[:, 1]
    result: dict = {"clips": images.shape[0], "elu": []}
    x = frame
    for index, layer in enumerate(model.encoder.net):
        x = layer(x)
        if isinstance(layer, torch.nn.ELU):
            result["elu"].append((index, spread(x), (x < -0.99).float().mean().item()))
    mean, _, _, phi_z = model.step(x, model.previous_action(actions, 1), state)
    decoder_input = torch.cat([phi_z, state[0]], dim=-1)
    shuffled = decoder_input[torch.randperm(decoder_input.shape[0])]
    changed, _ = model.decoder(shuffled + 3.0 * torch.randn_like(shuffled))
    result.update(
        features_spread=spread(x),
        state_spread=spread(state[0]),
        frame_spread=spread(mean),
        frame_error=(mean - frame).abs().mean().item(),
        decoder_change=(changed - mean).abs().mean().item(),
    )
    print(f"{path} ({result['clips']} test clips, frame 1)")
    for index, layer_spread, saturated in result["elu"]:
        print(f"  encoder ELU {index:2d}: spread {layer_spread:.6f}, saturated {saturated:6.1%}")
    print(f"  features spread {result['features_spread']:.2e}, LSTM state spread", end=" ")
    print(f"{result['state_spread']:.2e}")
    print(
        f"  decoded frame spread {result['frame_spread']:.4f}, mean abs error to the frame", end=" "
    )
    print(f"{result['frame_error']:.4f}")
    print(f"  decoder's change on a shuffled, perturbed input {result['decoder_change']:.4f}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path, help="VRNN fit checkpoints (.ckpt)")
    parser.add_argument("--clips", type=int, default=32, help="test clips to read (at most)")
    args = parser.parse_args()
    for path in args.checkpoints:
        probe(path, args.clips)


if __name__ == "__main__":
    main()
