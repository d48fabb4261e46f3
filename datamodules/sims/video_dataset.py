"""Generate BAIR-style pushing videos (:mod:`datamodules.sims.push_scene` driven by
:mod:`datamodules.sims.push_policy`) in the towel_pick array layout, time-major:

    imgs    [T, N, H, W, 3] uint8    frame t of episode n
    actions [T, N, 4] float32        the commanded (dx, dy, dz, grip) taken after frame t
    masks   [T, N, H, W] uint8       ground-truth segmentation of frame t (MuJoCo's segmentation
                                     rendering): 0 table and background, k + 1 object slot k,
                                     ``PUSHER_LABEL`` the pusher -- what the real BAIR file lacks

The stored action is the policy's command; the scene executes it with N(0, action_noise^2) noise
(:func:`~datamodules.sims.push_scene.executed_action`). The last action has no following frame,
as in the BAIR recordings. Episode n is drawn from its own child of ``SeedSequence(seed)``, so it
depends on the seed and n only.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict

import numpy as np
from tqdm.auto import tqdm

from datamodules.sims.push_policy import PushPolicy, PushPolicySettings
from datamodules.sims.push_scene import PushScene, PushSceneSettings, executed_action, scene_xml

GENERATOR_VERSION = (
    3  # bump when the scene's, policy's or generator's code changes what they record
)


# scene settings added after data sets were cached under the key; they enter it only when set
# away from their default, so that those data sets keep their names
KEYED_AWAY_FROM_DEFAULT = ("antialias", "pusher_rgb", "lighting")


def generation_settings(
    scene: PushSceneSettings,
    policy: PushPolicySettings,
    episodes: int,
    test_episodes: int,
    frames: int,
    seed: int,
) -> dict:
    """Everything the generated splits depend on: the cache key. The MJCF's hash covers scene
    edits that no setting names (colours, sizes, lights); the settings in
    ``KEYED_AWAY_FROM_DEFAULT`` enter it only when not at their default."""
    defaults = PushSceneSettings()
    scene_key = {
        name: value
        for name, value in asdict(scene).items()
        if name not in KEYED_AWAY_FROM_DEFAULT or value != getattr(defaults, name)
    }
    return {
        "scene": scene_key,
        "scene_xml_sha256": hashlib.sha256(scene_xml(scene).encode()).hexdigest()[:16],
        "policy": asdict(policy),
        "generator_version": GENERATOR_VERSION,
        "episodes": episodes,
        "test_episodes": test_episodes,
        "frames": frames,
        "seed": seed,
    }


def generate_video_episodes(
    scene_settings: PushSceneSettings,
    policy_settings: PushPolicySettings,
    episodes: int,
    frames: int = 30,
    seed: int | tuple[int, ...] = 0,
    progress: bool = True,
    record_states: bool = False,
    desc: str = "pushing videos",
) -> dict[str, np.ndarray]:
    """``imgs`` [T, N, H, W, 3] uint8, ``actions`` [T, N, 4] float32 (commanded) and ``masks``
    [T, N, H, W] uint8 (the ground-truth segmentation of each frame).

    ``record_states`` adds what the videos do not show, each at the time of frame t:
    ``executed_actions`` [T, N, 4] (with the noise), ``tip`` [T, N, 3] the commanded fingertip
    position (the pusher's target) and ``object_positions`` [T, N, K, 3] the object centres (NaN
    for missing objects, K the most objects an episode may have).
    """
    if episodes < 1 or frames < 1:
        raise ValueError(
            f"need at least one episode and one frame, got episodes={episodes}, frames={frames}"
        )
    size = scene_settings.image_size
    imgs = np.empty((frames, episodes, size, size, 3), dtype=np.uint8)
    actions = np.empty((frames, episodes, 4), dtype=np.float32)
    masks = np.empty((frames, episodes, size, size), dtype=np.uint8)
    if record_states:
        most = scene_settings.object_count_range[1]
        executed = np.empty((frames, episodes, 4), dtype=np.float32)
        tips = np.empty((frames, episodes, 3), dtype=np.float32)
        objects = np.full((frames, episodes, most, 3), np.nan, dtype=np.float32)
    children = np.random.SeedSequence(seed).spawn(episodes)
    scene = PushScene(scene_settings)
    try:
        for n in tqdm(range(episodes), desc=desc, unit="episode", disable=not progress):
            rng = np.random.default_rng(children[n])
            scene.reset(rng)
            policy = PushPolicy(
                policy_settings,
                scene_settings.metres_per_action,
                scene_settings.workspace,
                scene_settings.tip_height,
                rng,
            )
            radii = scene.object_radii()
            for t in range(frames):
                imgs[t, n] = scene.render()
                masks[t, n] = scene.render_segmentation()
                tip, positions = scene.target.copy(), scene.object_positions()
                command = policy.act(tip, positions, radii)
                noisy = executed_action(command, scene_settings.action_noise, rng)
                scene.step(noisy)
                actions[t, n] = command
                if record_states:
                    executed[t, n], tips[t, n] = noisy, tip
                    objects[t, n, : len(positions)] = positions
    finally:
        scene.close()
    out = {"imgs": imgs, "actions": actions, "masks": masks}
    if record_states:
        out.update(executed_actions=executed, tip=tips, object_positions=objects)
    return out
