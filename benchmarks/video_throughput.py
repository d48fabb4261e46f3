"""Pushing-video generator throughput, measured in one run.

* raw render: frames per second of ``PushScene.render`` alone (the state changes between frames);
* physics: milliseconds per frame of ``PushScene.step`` alone (``substeps`` physics steps);
* generation: end-to-end frames per second of ``generate_video_episodes`` (episode sampling,
  policy, noise, physics, rendering, array assembly) and its ratio to the raw render rate;
* pushing: the fraction of episodes in which some object moves more than 5 mm;
* ``--cloth``: the frame time with a flex towel added to the scene, against the rigid scene
  (why the scene has no cloth).

    .venv/bin/python benchmarks/video_throughput.py [--episodes 40] [--frames 30] [--image-size 64] [--simple] [--cloth]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from datamodules.sims.push_policy import PushPolicySettings
from datamodules.sims.push_scene import PushScene, PushSceneSettings, scene_xml
from datamodules.sims.video_dataset import generate_video_episodes

TOWEL = (
    '<flexcomp name="towel" type="grid" count="9 9 1" spacing="0.02 0.02 0.02" pos="0.05 0.05 0.01" '
    'radius="0.004" dim="2" mass="0.05" rgba="0.92 0.92 0.96 1"><edge equality="true" damping="0.002"/>'
    '<contact condim="3" selfcollide="none" contype="1" conaffinity="3"/></flexcomp>'
)


def raw_render_fps(scene: PushScene, frames: int) -> float:
    scene.reset(np.random.default_rng(0))
    scene.render()
    start = scene.target.copy()
    t0 = time.perf_counter()
    for i in range(frames):
        # a changing state, as in generation
        scene.set_target(start + (0.001 * (-1) ** i, 0.0, 0.0))
        scene.render()
    return frames / (time.perf_counter() - t0)


def physics_ms(scene: PushScene, frames: int) -> float:
    scene.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    t0 = time.perf_counter()
    for _ in range(frames):
        scene.step(rng.uniform(-1, 1, size=4))
    return (time.perf_counter() - t0) / frames * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--simple", action="store_true")
    parser.add_argument("--cloth", action="store_true")
    args = parser.parse_args()
    settings = PushSceneSettings(image_size=args.image_size, simple=args.simple)
    scene = PushScene(settings)
    raw = raw_render_fps(scene, 1000)
    physics = physics_ms(scene, 300)
    scene.close()
    t0 = time.perf_counter()
    data = generate_video_episodes(
        settings,
        PushPolicySettings(),
        args.episodes,
        args.frames,
        seed=0,
        progress=False,
        record_states=True,
    )
    gen_s = time.perf_counter() - t0
    frames = args.episodes * args.frames
    gen_fps = frames / gen_s
    objects = data["object_positions"]
    moved = np.nanmax(np.linalg.norm(objects - objects[:1], axis=-1), axis=(0, 2))
    variant = "simple" if args.simple else "full"
    print(
        f"raw render: {raw:.0f} frames/s ({1e3 / raw:.2f} ms/frame; {args.image_size} x {args.image_size}, "
        f"{variant} scene, shadows off)"
    )
    print(
        f"physics: {physics:.2f} ms/frame ({settings.substeps} substeps of {settings.timestep * 1e3:g} ms)"
    )
    print(
        f"generation: {gen_fps:.0f} frames/s end to end ({1e3 / gen_fps:.2f} ms/frame; {frames} frames, "
        f"{args.episodes} episodes, {gen_s:.1f} s)"
    )
    print(f"ratio generation/raw render = {gen_fps / raw:.2f}")
    print(
        f"pushing: {(moved > 0.005).mean():.0%} of episodes move an object > 5 mm "
        f"(median largest displacement {np.median(moved) * 1e3:.0f} mm)"
    )
    if args.cloth:
        towel = PushScene(
            settings, xml=scene_xml(settings).replace("</worldbody>", TOWEL + "</worldbody>")
        )
        cloth_raw, cloth_physics = raw_render_fps(towel, 300), physics_ms(towel, 100)
        towel.close()
        rigid_ms, cloth_ms = 1e3 / raw + physics, 1e3 / cloth_raw + cloth_physics
        print(
            f"cloth: {cloth_ms:.1f} ms/frame (render {1e3 / cloth_raw:.2f} + physics {cloth_physics:.2f}) "
            f"against {rigid_ms:.1f} ms/frame rigid: {cloth_ms / rigid_ms:.1f}x"
        )


if __name__ == "__main__":
    main()
