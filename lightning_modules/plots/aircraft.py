"""Figures of the latent MA-AIRL paper on the terminal-airspace scenes: takeoff rollouts for many z
drawn across the prior against the pilot's own track (Figure 4), and the learned reward over a grid
of next positions around a departing aircraft (Figure 6), with the number that reads it."""

from __future__ import annotations

import torch

from lightning_modules.plots.traffic import _plt, reward_grid


def first_takeoff(batch: dict, scene: int = 0) -> int | None:
    """The first generated (``train``) departing aircraft of the scene alive at its first two
    steps (the figures start from its state at t = 0 and its recorded step), or None."""
    alive = batch["alive"][scene]
    egos = batch["train"][scene] & batch["takeoff"][scene] & alive[0] & alive[1]
    egos = torch.nonzero(egos)[:, 0]
    return int(egos[0]) if len(egos) else None


def takeoff_rollouts(rollouts: torch.Tensor, batch: dict, agent: int):
    """Figure 4: ``rollouts [K, 1, T, N, 6]`` of one departing aircraft for K z ~ p(z) (mean
    actions), as a density of positions over the plan view (km from the airport's reference
    point) and as altitude against time, with the pilot's track in green and the rollout of the
    first z in red. The other aircraft fly their recorded tracks."""
    plt = _plt()
    paths = rollouts[:, 0, :, agent].cpu().numpy()  # [K, T, 6]
    expert = batch["state"][0, :, agent].cpu().numpy()
    alive = batch["alive"][0, :, agent].cpu().numpy().astype(bool)
    fig, (plan, side) = plt.subplots(1, 2, figsize=(10, 4.2), width_ratios=(1.2, 1))
    xy = paths[..., :2].reshape(-1, 2) / 1000.0
    span = max(float(abs(xy).max()), float(abs(expert[alive, :2]).max()) / 1000.0) * 1.05
    plan.hist2d(xy[:, 0], xy[:, 1], bins=60, range=[[-span, span]] * 2, cmap="Blues", cmin=1)
    plan.plot(*(expert[alive, :2].T / 1000.0), color="tab:green", lw=2.5, label="pilot (expert)")
    plan.plot(*(paths[0, :, :2].T / 1000.0), color="tab:red", lw=1.5, label="rollout, one z")
    plan.scatter([0], [0], marker="*", s=120, color="black", label="airport")
    plan.set_aspect("equal")
    plan.set_xlabel("east (km)")
    plan.set_ylabel("north (km)")
    plan.legend(fontsize=7, loc="lower left")
    plan.set_title(f"positions of {len(paths)} rollouts, z ~ N(0, I)", fontsize=9)
    steps = range(paths.shape[1])
    for p in paths:
        side.plot(steps, p[:, 2], color="tab:blue", alpha=0.2, lw=1)
    side.plot(
        [t for t in steps if alive[t]], expert[alive, 2], color="tab:green", lw=2.5, label="pilot"
    )
    side.plot(steps, paths[0, :, 2], color="tab:red", lw=1.5, label="rollout, one z")
    side.set_xlabel("step")
    side.set_ylabel("altitude (m)")
    side.legend(fontsize=7)
    side.set_title("altitude: the path of ascent", fontsize=9)
    fig.tight_layout()
    return fig


def _next_offsets(batch: dict, scene: int, agent: int, cells: int, reach: float) -> torch.Tensor:
    """Offsets of the grid of next positions: ``reach`` times the recorded step's horizontal
    displacement on each side of the current position."""
    state = batch["state"][scene]
    step = float((state[1, agent, :2] - state[0, agent, :2]).norm())
    return torch.linspace(-reach * max(step, 1.0), reach * max(step, 1.0), cells)


@torch.no_grad()
def reward_expert_percentile(
    model, batch: dict, scene: int, agent: int, cells: int = 21, reach: float = 2.0
) -> float:
    """Mid-rank of the reward of the pilot's recorded next position among the rewards of the grid of
    next positions around it (:func:`_next_offsets`): the share of cells below it, ties counted
    half. 1 when the reward peaks where the pilot flies, 0.5 for a reward blind to the flight path
    (Figure 6's reading: "rewards are clearly correlated with the flight path of the pilot")."""
    offsets = _next_offsets(batch, scene, agent, cells, reach)
    r = reward_grid(model, batch, offsets, offsets, scene=scene, agent=agent, relative_y=True)
    state = batch["state"][scene]
    move = state[1, agent, :2] - state[0, agent, :2]
    own = reward_grid(
        model, batch, move[:1], move[1:], scene=scene, agent=agent, relative_y=True
    ).reshape(())
    return float(((r < own).float() + 0.5 * (r == own).float()).mean())


@torch.no_grad()
def reward_map(model, batch: dict, agent: int, cells: int = 41, reach: float = 3.0):
    """Figure 6: r(s_0, s_1 | z) of one aircraft over a grid of next positions around it
    (altitude, velocity and the other aircraft kept; z = the expert's own), normalised to [0, 1]
    as in the paper, with the pilot's recorded track over the scene."""
    plt = _plt()
    offsets = _next_offsets(batch, 0, agent, cells, reach)
    r = reward_grid(model, batch, offsets, offsets, agent=agent, relative_y=True)
    r = ((r - r.min()) / (r.max() - r.min()).clamp(min=1e-12)).cpu().numpy()
    state = batch["state"][0, :, agent].cpu().numpy()
    alive = batch["alive"][0, :, agent].cpu().numpy().astype(bool)
    x0, y0 = state[0, :2]
    extent = [float(x0 + offsets[0]), float(x0 + offsets[-1])]
    extent += [float(y0 + offsets[0]), float(y0 + offsets[-1])]
    fig, ax = plt.subplots(figsize=(5, 4.2))
    image = ax.imshow(r, origin="lower", extent=[e / 1000.0 for e in extent], cmap="viridis")
    track = state[alive, :2] / 1000.0
    ax.plot(track[:, 0], track[:, 1], color="white", lw=1.5, label="pilot's track")
    ax.scatter([x0 / 1000.0], [y0 / 1000.0], color="white", marker="o", s=25, label="now")
    ax.scatter(
        [state[1, 0] / 1000.0], [state[1, 1] / 1000.0], color="red", s=25, label="recorded next"
    )
    ax.set_xlim(extent[0] / 1000.0, extent[1] / 1000.0)
    ax.set_ylim(extent[2] / 1000.0, extent[3] / 1000.0)
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("r(s_t, s_t+1 | z) over next positions", fontsize=9)
    fig.colorbar(image, ax=ax, label="reward, normalised")
    fig.tight_layout()
    return fig
