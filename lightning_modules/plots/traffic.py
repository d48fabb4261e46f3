"""Figures of the latent MA-AIRL paper on the traffic scenes: rollouts over many z against the
expert trajectory (Figure 3) and the learned reward over a grid of next positions (Figure 5)."""

from __future__ import annotations

import torch


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def first_ego(batch: dict) -> int:
    return int(torch.nonzero(batch["train"][0])[0, 0])


def rollout_density(rollouts: torch.Tensor, batch: dict, classes: torch.Tensor | None = None):
    """Figure 3: ``rollouts [K, 1, T, N, 4]`` of the first ego agent of the scene, with the expert;
    with ``classes [K]`` (the class of z each rollout was given), one colour per class."""
    plt = _plt()
    i = first_ego(batch)
    markings = batch["context"][0].cpu().numpy()
    fig, ax = plt.subplots(figsize=(8, 2.6))
    for m in markings:
        ax.axhline(m, color="grey", lw=0.8, ls="-" if m in (markings[0], markings[-1]) else "--")
    paths = rollouts[:, 0, :, i, :2].cpu().numpy()
    labels = [None] * len(paths) if classes is None else [int(c) for c in classes]
    for k, (p, c) in enumerate(zip(paths, labels)):
        colour = "tab:blue" if c is None else f"C{c % 10}"
        first = c is not None and labels.index(c) == k  # one legend entry per class
        ax.plot(
            p[:, 0], p[:, 1], color=colour, alpha=0.4, lw=1, label=f"z class {c}" if first else None
        )
    expert = batch["state"][0, :, i, :2].cpu().numpy()
    ax.plot(expert[:, 0], expert[:, 1], color="black", lw=2, label="expert")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.invert_yaxis()
    drawn = "z ~ p(z)" if classes is None else "Gaussian part of z ~ p, class fixed"
    ax.set_title(
        f"{len(paths)} rollouts, {drawn}, other vehicles at their expert states", fontsize=9
    )
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


@torch.no_grad()
def reward_grid(
    model,
    batch: dict,
    xs: torch.Tensor,
    ys: torch.Tensor,
    scene: int = 0,
    agent: int | None = None,
    relative_y: bool = False,
) -> torch.Tensor:
    """r(s_0, s_1 | z) of one ego agent (default: the scene's first) ``[len(ys), len(xs)]`` for
    next positions (x_0 + xs, ys), or (x_0 + xs, y_0 + ys) with ``relative_y``, the rest of s_1
    (velocity; altitude for aircraft) and every other agent kept; z = the expert's own
    (:meth:`posterior_latent`: q's mean, or none), inferred once for the scene."""
    one = {k: v[scene : scene + 1] if torch.is_tensor(v) else v for k, v in batch.items()}
    i = first_ego(one) if agent is None else agent
    grid_x, grid_y = torch.meshgrid(xs, ys, indexing="xy")
    g = grid_x.numel()
    expanded = {
        k: v.expand(g, *v.shape[1:]).clone() if torch.is_tensor(v) else v for k, v in one.items()
    }
    states = expanded["state"][:, :2].clone()
    states[:, 1, i, 0] = one["state"][0, 0, i, 0] + grid_x.flatten()
    states[:, 1, i, 1] = grid_y.flatten() + (one["state"][0, 0, i, 1] if relative_y else 0.0)
    sub = {**expanded, "state": expanded["state"][:, :2], "alive": expanded["alive"][:, :2]}
    z = model.posterior_latent(one)
    z = z.expand(g, *z.shape[1:]) if z is not None else None
    return model.reward_of(states, sub, z)[:, 0, i].reshape(len(ys), len(xs))


@torch.no_grad()
def reward_lane_contrast(model, batch: dict, scene: int = 0) -> float:
    """Mean r on the lane centres minus mean r on the inner lane markings, at the expert's next
    advance along the road: > 0 for a reward that encodes the lanes (Figure 5's reading)."""
    one = {k: v[scene : scene + 1] if torch.is_tensor(v) else v for k, v in batch.items()}
    i = first_ego(one)
    markings = one["context"][0]
    advance = (one["state"][0, 1, i, 0] - one["state"][0, 0, i, 0]).reshape(1)
    centres = (markings[1:] + markings[:-1]) / 2
    r = reward_grid(model, one, advance, torch.cat([centres, markings[1:-1]]))[:, 0]
    return float(r[: len(centres)].mean() - r[len(centres) :].mean())


def close_leaders(batch: dict, scene: int, within: float = 40.0) -> list[tuple[int, int]]:
    """(ego, leader) pairs of the scene: every trained agent alive at steps 0 and 1 whose nearest
    vehicle ahead in its lane (|dy| below half a lane) is at most ``within`` metres ahead at step 0."""
    state, alive = batch["state"][scene], batch["alive"][scene]
    half_lane = float((batch["context"][scene][1:] - batch["context"][scene][:-1]).min()) / 2
    pairs = []
    for i in torch.nonzero(batch["train"][scene])[:, 0].tolist():
        if not (alive[0, i] and alive[1, i]):
            continue
        dx = state[0, :, 0] - state[0, i, 0]
        same_lane = (state[0, :, 1] - state[0, i, 1]).abs() < half_lane
        ahead = alive[0] & alive[1] & same_lane & (dx > 0) & (dx <= within)
        if ahead.any():
            j = int(torch.where(ahead, dx, torch.full_like(dx, float("inf"))).argmin())
            pairs.append((i, j))
    return pairs


def reward_leader_contrast(model, batch: dict, scene: int = 0, margin: float = 1.0) -> float | None:
    """Mean over the scene's egos with a close leader (:func:`close_leaders`) of r with the ego's
    next position just behind the leader's next position (its length plus ``margin`` back) minus r
    just in front of it (the ego's length plus ``margin`` ahead), in the leader's lane: > 0 for a
    reward that keeps a car behind its leader rather than through it (Figure 5's reading). None
    when no ego has a close leader."""
    size, state = batch["size"][scene], batch["state"][scene]
    values = []
    for i, j in close_leaders(batch, scene):
        leader_x = float(state[1, j, 0] - state[0, i, 0])  # offsets from the ego's x at step 0
        behind = leader_x - float(size[j, 0]) - margin
        front = leader_x + float(size[i, 0]) + margin
        xs = torch.tensor([behind, front], dtype=state.dtype)
        r = reward_grid(model, batch, xs, state[1, j, 1].reshape(1), scene=scene, agent=i)[0]
        values.append(float(r[0] - r[1]))
    return sum(values) / len(values) if values else None


@torch.no_grad()
def reward_heatmap(model, batch: dict, cells: int = 41):
    """Figure 5: r(s_0, s_1) of the first ego agent for next positions on a grid around it
    (velocity kept), z = the inferred q-mean (or none)."""
    plt = _plt()
    i = first_ego(batch)
    state = batch["state"]
    s0 = state[0, 0, i]
    dt_dx = max(float(state[0, 1, i, 0] - s0[0]), 1.0)
    xs = torch.linspace(0.0, 2.0 * dt_dx, cells)
    markings = batch["context"][0]
    ys = torch.linspace(float(markings[0]), float(markings[-1]), cells)
    r = reward_grid(model, batch, xs, ys).cpu().numpy()
    fig, ax = plt.subplots(figsize=(5, 3))
    image = ax.imshow(
        r,
        origin="upper",
        aspect="auto",
        extent=[0, float(xs[-1]), float(ys[-1]), float(ys[0])],
        cmap="viridis",
    )
    ax.scatter(
        [float(state[0, 1, i, 0] - s0[0])],
        [float(state[0, 1, i, 1])],
        c="red",
        s=20,
        label="expert next",
    )
    for m in markings.cpu().numpy():
        ax.axhline(m, color="white", lw=0.6, ls="--")
    ax.set_xlabel("advance along the road (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="upper right")
    fig.colorbar(image, ax=ax, label="r(s_t, s_t+1)")
    fig.tight_layout()
    return fig


HEALTH_PANELS = (
    (
        "discriminator",
        ("train/d_expert_epoch", "train/d_generated_epoch", "train/d_expert_hat_epoch"),
    ),
    ("adversarial term -log D(tau, z)", ("train/adversarial_epoch",)),
    ("KL(q || p) (nats)", ("train/kl_epoch",)),
    ("reward gradient norm at generated states", ("train/reward_grad_norm_epoch",)),
)


def training_health(history: dict[str, list[tuple[int, float]]]):
    """Per-epoch health of Algorithm 1 from ``{metric: [(epoch, value), ...]}``: D's outputs with the
    healthy band 0.1-0.9, the adversarial term, KL(q || p) and the reward's gradient norm."""
    plt = _plt()
    fig, axes = plt.subplots(
        1, len(HEALTH_PANELS), figsize=(4 * len(HEALTH_PANELS), 3), squeeze=False
    )
    for ax, (title, keys) in zip(axes[0], HEALTH_PANELS):
        for key in keys:
            points = history.get(key) or []
            if points:
                epochs, values = zip(*points)
                ax.plot(
                    epochs, values, marker="o", ms=3, label=key.split("/")[1].removesuffix("_epoch")
                )
        if title == "discriminator":
            ax.axhspan(0.1, 0.9, color="tab:green", alpha=0.08, label="healthy D(generated)")
            ax.set_ylim(-0.02, 1.02)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("epoch")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
