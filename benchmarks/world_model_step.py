"""Cost of the video world models, measured in one run.

* decoder: forward + backward milliseconds per slot-frame of the spatial broadcast decoder, the
  project's factorised first layer (Linear(z) + conv(coordinates)) against the plain layer that
  convolves the tiled latent, at the given image size / width / kernel;
* training step: seconds per step of ours, OP3-style and the VRNN at the CPU scale of
  ``configs/ocssm/base.yaml`` (batch, K, D, I, J, rollout length given below), and per test clip
  of sampling ``--futures`` rollouts.

    .venv/bin/python benchmarks/world_model_step.py [--image-size 32] [--channels 16] [--kernel 3]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn

from lightning_modules.components.broadcast_decoder import SpatialBroadcastDecoder, coordinate_grid
from lightning_modules.conditional_vrnn import ConditionalVRNN
from lightning_modules.object_centric_ssm import ObjectCentricSSM


class TiledDecoder(nn.Module):
    """The textbook broadcast decoder: concatenate the tiled latent with coordinates, convolve."""

    def __init__(self, reference: SpatialBroadcastDecoder, latent_dim: int, channels: int, kernel: int) -> None:
        super().__init__()
        self.size = reference.grid_size
        self.first = nn.Conv2d(latent_dim + 2, channels, kernel)
        self.rest = reference.net

    def forward(self, z):
        n, d = z.shape
        grid = coordinate_grid(self.size, self.size).expand(n, 2, self.size, self.size)
        return self.rest(self.first(torch.cat([z.view(n, d, 1, 1).expand(n, d, self.size, self.size), grid], 1)))


def timed(fn, repeats: int = 3) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image-size", type=int, default=32)
    parser.add_argument("--channels", type=int, default=16)
    parser.add_argument("--kernel", type=int, default=3)
    parser.add_argument("--slots", type=int, default=4)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--rollout", type=int, default=4)
    parser.add_argument("--futures", type=int, default=20)
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"torch threads: {torch.get_num_threads()}")

    latent, n = 32, 128
    decoder = SpatialBroadcastDecoder(latent, args.image_size, args.channels, kernel_size=args.kernel)
    tiled = TiledDecoder(decoder, latent, args.channels, args.kernel)
    z = torch.randn(n, latent, requires_grad=True)
    factorised_ms = timed(lambda: sum(o.sum() for o in decoder(z)).backward()) / n * 1e3
    tiled_ms = timed(lambda: tiled(z).sum().backward()) / n * 1e3
    print(f"decoder {args.image_size}x{args.image_size}, {args.channels} ch, {args.kernel}x{args.kernel}: "
          f"factorised {factorised_ms:.2f} ms / slot-frame, tiled {tiled_ms:.2f} ms, ratio {tiled_ms / factorised_ms:.2f}")

    common = dict(image_size=args.image_size, decoder_channels=args.channels, decoder_kernel=args.kernel, eval_rollouts=args.futures)
    ssm = dict(slots=args.slots, latent_dim=32, refinement_steps=(3, 2), refinement_channels=16, hidden=64,
               geco_target=[[0, -6500.0]], **common)
    models = {
        "ours": ObjectCentricSSM(**ssm),
        "op3": ObjectCentricSSM(**ssm, discovery_prior="dynamics", rollout_objective="mean", train_rollouts=[[0, 1]]),
        "vrnn": ConditionalVRNN(latent_dim=32, hidden=128, geco_target=[[0, -3500.0]], **common),
    }
    frames = 2 + args.rollout
    images = torch.rand(args.batch, frames, 3, args.image_size, args.image_size)
    actions = torch.randn(args.batch, frames, 4)
    for name, model in models.items():
        model.train()

        def step():
            model.zero_grad()
            model.loss(images, actions, args.rollout, step=0)["loss"].backward()

        seconds = timed(step, repeats=2)
        model.eval()
        sample = timed(lambda: model.sample_rollouts(images, actions, args.rollout, args.futures), repeats=1)
        print(f"{name:5s} training step (batch {args.batch}, rollout {args.rollout}): {seconds:.2f} s; "
              f"{args.futures} futures: {sample / args.batch:.2f} s per clip")


if __name__ == "__main__":
    main()
