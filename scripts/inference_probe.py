"""Can the MA-AIRL inference network read the drivers' styles from their trajectories at all?

A supervised probe, outside Algorithm 1: train q(z | tau) alone by regression of its mean onto
the agents' standardised true styles (the generator knows them), then report the test R^2 of
each style per epoch, beside the linear ceiling of six trajectory summaries
(``test/style_r2_trajectory_*`` of the model's test). If q cannot reach the ceiling here, no
objective will make z carry the style.

    .venv/bin/python scripts/inference_probe.py --inference-input states          # about 40 s
    .venv/bin/python scripts/inference_probe.py --inference-input states_actions

Defaults are ``configs/maairl/style_visible.yaml``'s traffic (flow 0.6, entry at 18-24 m/s).
"""

from __future__ import annotations

import argparse
import time

import torch

from datamodules.traffic import TrafficDataModule
from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL
from lightning_modules.metrics.style_recovery import style_r2, trajectory_features


def collect_r2(model: LatentMultiAgentAIRL, loader, source: str) -> torch.Tensor:
    """Test R^2 of each style from q's mean (``source="q"``) or the trajectory summaries."""
    features, styles = [], []
    with torch.no_grad():
        for batch in loader:
            ego = batch["train"]
            if source == "q":
                features.append(model.infer(batch).loc[ego])
            else:
                features.append(trajectory_features(batch["state"], batch["alive"])[ego])
            styles.append(batch["style"][ego])
    return style_r2(torch.cat(features), torch.cat(styles))


def rounded(names, values: torch.Tensor) -> dict[str, float]:
    return {name: round(float(v), 3) for name, v in zip(names, values)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--inference-input", choices=["states", "states_actions"], default="states")
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--flow", type=float, default=0.6)
    parser.add_argument("--entry-speed", type=float, nargs=2, default=(18.0, 24.0))
    parser.add_argument("--cache-dir", default="data")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    dm = TrafficDataModule(
        recordings=5,
        duration=60.0,
        flow=args.flow,
        steps=16,
        entry_speed=tuple(args.entry_speed),
        batch_size=8,
        cache_dir=args.cache_dir,
    )
    dm.prepare_data()
    dm.setup("fit")
    dm.setup("test")
    model = LatentMultiAgentAIRL(hidden=64, latent_dim=4, inference_input=args.inference_input)
    model.adopt_action_statistics(dm)
    names = dm.style_names
    ceiling = collect_r2(model, dm.test_dataloader(), "trajectory")
    print(
        "linear ceiling (trajectory summaries):",
        dict(zip(names, ceiling.round(decimals=3).tolist())),
    )
    optimizer = torch.optim.Adam(model.inference.parameters(), 1e-3)
    start = time.time()
    for epoch in range(args.epochs):
        for batch in dm.train_dataloader():
            ego = batch["train"]
            if not ego.any():
                continue
            target = torch.nan_to_num((batch["style"] - dm.style_mean) / dm.style_std)
            loss = (model.infer(batch).loc[ego] - target[ego]).square().mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        r2 = collect_r2(model, dm.test_dataloader(), "q")
        print(
            f"epoch {epoch + 1:2d} ({time.time() - start:4.0f} s): train loss {loss.item():.3f}, test R2",
            rounded(names, r2),
            flush=True,
        )


if __name__ == "__main__":
    main()
