"""Pictures of an env step: a chase view with the robot's camera class map as an inset.

``rgb_array`` frames are drawn with TinyRenderer (a chase camera behind and above the robot)
and numpy; the inset shows the camera's class map with its six regions outlined, the regions
the ACL consulted in the current decision filled brighter, and the executed action written
beneath. ``human`` mode is the PyBullet GUI, whose camera follows the robot.
"""

from __future__ import annotations

import math

import numpy as np

from marl_attn.world.bullet import pybullet as p
from marl_attn.world.palette import colour_of

WIDTH, HEIGHT = 480, 360  # [px] of an rgb_array frame
INSET_SCALE = 3
CHASE_DISTANCE = 0.45  # [m] behind the robot
CHASE_HEIGHT = 0.30  # [m] above the ground
REGION_OF_LDE = {0: 0, 1: 1, 2: 2, 3: 3, 4: 4, 5: 5}  # lde index -> region index (IR has none)


def chase_frame(world, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """(H, W, 3) uint8 TinyRenderer view from behind and above the robot."""
    world.sync()
    x, y, yaw = world.pose.x, world.pose.y, world.pose.yaw
    eye = [x - CHASE_DISTANCE * math.cos(yaw), y - CHASE_DISTANCE * math.sin(yaw), CHASE_HEIGHT]
    target = [x + 0.25 * math.cos(yaw), y + 0.25 * math.sin(yaw), 0.0]
    c = world.client
    view = c.computeViewMatrix(eye, target, [0, 0, 1])
    proj = c.computeProjectionMatrixFOV(50.0, width / height, 0.01, 5.0)
    _, _, rgba, _, _ = c.getCameraImage(
        width,
        height,
        view,
        proj,
        renderer=p.ER_TINY_RENDERER,
        lightAmbientCoeff=0.8,
        lightDiffuseCoeff=0.3,
        lightSpecularCoeff=0.0,
        shadow=0,
        flags=p.ER_NO_SEGMENTATION_MASK,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[..., :3].copy()


def camera_inset(classes: np.ndarray, region_id: np.ndarray, consulted=()) -> np.ndarray:
    """The class map scaled up, regions outlined in grey, consulted regions in yellow."""
    k = INSET_SCALE
    img = colour_of(classes).repeat(k, axis=0).repeat(k, axis=1).astype(np.int16)
    regions = region_id.reshape(classes.shape).repeat(k, axis=0).repeat(k, axis=1)
    for r in consulted:
        sel = regions == r
        img[sel] = (img[sel] * 0.55 + np.array([255, 230, 0]) * 0.45).astype(np.int16)
    edge = np.zeros(regions.shape, dtype=bool)
    edge[:, 1:] |= regions[:, 1:] != regions[:, :-1]
    edge[1:, :] |= regions[1:, :] != regions[:-1, :]
    img[edge] = (120, 120, 120)
    img = np.pad(img, ((2, 2), (2, 2), (0, 0)), constant_values=255)
    return img.astype(np.uint8)


def render_frame(env, world, scale: int = 1) -> np.ndarray:
    """The env's rgb_array frame: chase view, camera inset, executed action and situation.

    ``scale`` > 1 shrinks the picture by that factor (Pillow's Lanczos filter) and writes the
    caption at the small size, so that it stays readable (the GIF of a run uses 2).
    """
    from marl_attn.env.task import LDES

    frame = chase_frame(world)
    info = env.last_info or {}
    # The decision this frame shows: the consultations so far, or those of the motor action.
    names = info.get("consulted", [])
    consulted = [REGION_OF_LDE[LDES.index(n)] for n in names if LDES.index(n) in REGION_OF_LDE]
    inset = camera_inset(world.sensing.classes, world.camera.region_id, consulted)
    h, w, _ = inset.shape
    frame[8 : 8 + h, WIDTH - 8 - w : WIDTH - 8] = inset
    lines = [
        f"phase {env.phase}  {info.get('situation', '')}",
        f"action: {info.get('motor_action_name') or '-'}  by {info.get('chosen_by') or '-'}",
    ]
    if env.phase == 3:
        lines.append(f"consulted: {', '.join(info.get('consulted', [])) or '-'}")
    if scale > 1:
        return _write_small(frame, lines, scale)
    return _write(frame, lines)


def _write(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """Text in the lower left corner (Pillow's default bitmap font)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    y = frame.shape[0] - 14 * len(lines) - 8
    draw.rectangle([4, y - 4, 300, frame.shape[0] - 4], fill=(0, 0, 0))
    for line in lines:
        draw.text((8, y), line, fill=(255, 255, 255))
        y += 14
    return np.asarray(img, dtype=np.uint8).copy()


CAPTION_PX = 10  # [px] height of the caption's letters in a shrunk frame


def _write_small(frame: np.ndarray, lines: list[str], scale: int) -> np.ndarray:
    """The frame shrunk by ``scale`` (Lanczos), the caption drawn at that size."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    img = img.resize((img.width // scale, img.height // scale), Image.Resampling.LANCZOS)
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=CAPTION_PX)
    step = CAPTION_PX + 2
    y = img.height - step * len(lines) - 3
    width = max(draw.textlength(line, font=font) for line in lines)
    draw.rectangle([1, y - 2, min(img.width - 2, 6 + width), img.height - 2], fill=(0, 0, 0))
    for line in lines:
        draw.text((4, y), line, fill=(255, 255, 255), font=font)
        y += step
    return np.asarray(img, dtype=np.uint8).copy()


def follow_in_gui(world) -> None:
    """Point the PyBullet GUI's camera at the robot (human mode)."""
    world.sync()
    world.client.resetDebugVisualizerCamera(
        cameraDistance=0.5,
        cameraYaw=math.degrees(world.pose.yaw) - 90.0,
        cameraPitch=-35.0,
        cameraTargetPosition=[world.pose.x, world.pose.y, 0.0],
    )
