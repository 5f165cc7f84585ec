"""A GIF of the trained ACL driving, its attended regions highlighted (the env's rgb_array)."""

from __future__ import annotations

import os
from pathlib import Path


def drive_gif(env, agents: dict, path, seed: int, max_motor_steps: int = 300,
              every: int = 2, scale: int = 2) -> Path:  # fmt: skip
    """Drive phase 3 greedily (no learning) and write every ``every``-th motor step's frame.

    ``env`` must have been made with ``render_mode="rgb_array"``; frames are shrunk by
    ``scale`` with a Lanczos filter, their caption written at the GIF's size. The file is
    written atomically.
    """
    from PIL import Image

    from marl_attn.env.render import render_frame

    path = Path(path)
    acl = agents["acl"]
    greedy = getattr(acl, "greedy", None)
    if greedy is not None:
        acl.greedy = True
    frames = []
    try:
        obs, _ = env.reset(seed=seed, options={"phase": 3})
        prev = {a: None for a in env.agents}
        motor = 0
        while env.agents and motor < max_motor_steps:
            actions = {a: agents[a].act(obs[a], prev[a]) for a in env.agents}
            obs, _, _, _, prev = env.step(actions)
            info = next(iter(prev.values()))
            if info["motor_step"]:
                if motor % every == 0:
                    frames.append(Image.fromarray(render_frame(env, env.world, scale)))
                motor += 1
    finally:
        if greedy is not None:
            acl.greedy = greedy
    if not frames:
        raise RuntimeError("the episode ended before its first motor step: no frames")
    tmp = path.with_name(path.stem + ".tmp.gif")
    duration = int(1000 * env.scenario.physics.control_period * every)
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=duration, loop=0)
    os.replace(tmp, path)
    return path


def frame_count(path) -> int:
    from PIL import Image

    with Image.open(path) as im:
        return int(getattr(im, "n_frames", 1))
