"""Does a trained MA-AIRL discriminator win through its log pi term alone? (eq. 11)

logit D(s, a) = r(s, s') - log pi(a | s, z). The generator's own draws a = mu + sigma eps have
-log pi = d (log sigma + log(2 pi) / 2 + 1 / 2) on average, whatever the policy has learned; the
expert's actions (replayed with the same noise, ``expert_noise``) have -log pi = that plus
||a_E - mu||^2 / (2 sigma^2). When the policy's mean misses the expert's action by several sigma,
D(expert) - D(generated) is large before r has learned anything, and D saturates by construction.

This probe reads a checkpoint and reports, on the test scenes, teacher-forced on the expert's
states with z = q's mean: the per-axis RMS of (a_E - mu) / sigma, the mean -log pi of the expert's
noisy actions and of the generator's draws (nats per agent-step), and the rewards of both.

    .venv/bin/python scripts/policy_density_probe.py checkpoints/<experiment>/<run>/last.ckpt
"""

from __future__ import annotations

import argparse
import importlib
import math

import torch

from lightning_modules.checkpoint_file import checkpoint_classes, read_checkpoint, saved_init_args
from lightning_modules.latent_ma_airl import LatentMultiAgentAIRL


def build(path: str):
    """The model and its DataModule, from the hyper-parameters the checkpoint holds."""
    checkpoint = read_checkpoint(path, field="checkpoint")
    model = LatentMultiAgentAIRL(**saved_init_args(checkpoint, "hyper_parameters", path))
    model.on_load_checkpoint(checkpoint)  # an earlier version's keys
    model.load_state_dict(checkpoint["state_dict"])
    model.eval()
    dm_hparams = saved_init_args(checkpoint, "datamodule_hyper_parameters", path)
    data_class = checkpoint_classes(checkpoint)[1]
    if data_class is None:
        raise ValueError(f"{path}: no DataModule class path in the checkpoint's hyper-parameters")
    module, _, name = data_class.rpartition(".")
    dm = getattr(importlib.import_module(module), name)(**dm_hparams)
    return model, dm


@torch.no_grad()
def measure(model: LatentMultiAgentAIRL, loader, seed: int = 0) -> dict[str, object]:
    torch.manual_seed(seed)
    sq, n_steps = 0.0, 0
    nll_expert, nll_generated, r_expert, r_generated = [], [], [], []
    for batch in loader:
        ego = batch["train"]
        if not ego.any():
            continue
        z = model.posterior_latent(batch)
        mask = (ego[:, None, :] & batch["alive"][:, 1:] & batch["alive"][:, :-1]).float()
        # teacher-forced mean on the expert's states
        enc = model.encodings(model.policy.encoder, batch["state"], batch)
        mean = model.policy.sequence(enc[:, :-1], z)
        a_e = model.expert_actions(batch)
        sq = sq + (((a_e - mean) / model.policy_std).square() * mask[..., None]).sum((0, 1, 2))
        n_steps += mask.sum()
        # D's two inputs: the expert replayed with the generator's noise, and the generator's draws
        expert_states, expert_a = model.expert_for_discriminator(batch)
        z_gen = model.prior_sample(batch)
        gen_states, gen_a, _ = model.rollout(batch, z_gen, sample=True)
        for states, actions, z_d, nll, rew in (
            (expert_states, expert_a, z, nll_expert, r_expert),
            (gen_states, gen_a, z_gen, nll_generated, r_generated),
        ):
            log_pi = model.log_policy(states, actions, batch, z_d)
            reward = model.reward_of(states, batch, z_d)
            nll.append(float(-(log_pi * mask).sum() / mask.sum()))
            rew.append(float((reward * mask).sum() / mask.sum()))
    d = model.policy_std.numel()
    floor = float(model.log_policy_std.sum()) + d * (0.5 * math.log(2 * math.pi) + 0.5)
    mean_of = lambda xs: sum(xs) / len(xs)  # noqa: E731
    return {
        "rms_error_sigmas_per_axis": [round(float(v), 2) for v in (sq / n_steps).sqrt()],
        "nll_expert_nats": round(mean_of(nll_expert), 2),
        "nll_generated_nats": round(mean_of(nll_generated), 2),
        "nll_of_a_draw_nats": round(floor, 2),
        "reward_expert": round(mean_of(r_expert), 3),
        "reward_generated": round(mean_of(r_generated), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--split", choices=["val", "test"], default="test")
    args = parser.parse_args()
    for path in args.checkpoints:
        model, dm = build(path)
        dm.prepare_data()
        dm.setup("test" if args.split == "test" else "fit")
        model.adopt_action_statistics(dm)
        loader = dm.test_dataloader() if args.split == "test" else dm.val_dataloader()
        print(path, measure(model, loader), flush=True)


if __name__ == "__main__":
    main()
