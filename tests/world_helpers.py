"""Helpers of the world tests: scenarios, a straight test road, and placing things by hand."""

from __future__ import annotations

import math

import numpy as np
from pinned import FIXED_START

from marl_attn.scenario import Scenario, load_scenario
from marl_attn.world import epuck, scene
from marl_attn.world.records import Sensing

#: A stadium-shaped road: two 2 m straights (y = 0 driving +x, y = 1 driving -x) joined by
#: half circles of about 0.5 m radius. The spline through the points stays within 3 mm of
#: y = 0 for arc lengths 0.3 .. 1.7 m (curvature under 0.25 1/m there).
STADIUM = [
    [0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0], [2.0, 0.0], [2.45, 0.12], [2.6, 0.5],
    [2.45, 0.88], [2.0, 1.0], [1.5, 1.0], [1.0, 1.0], [0.5, 1.0], [0.0, 1.0], [-0.45, 0.88],
    [-0.6, 0.5], [-0.45, 0.12],
]  # fmt: skip
#: [m] arc length of the stadium's straight where the tests put the robot.
STRAIGHT_START = 0.5
#: [m] centre distance of two touching E-pucks.
TOUCH = 2 * epuck.BODY_RADIUS


def make_scenario(name: str = "paper", /, **overrides) -> Scenario:
    """A bundled scenario (or a file) with dotted-path overrides, e.g. ``camera.renderer``;
    the start pose fixed (no jitter) unless the overrides say otherwise."""
    return load_scenario(name, **{**FIXED_START, **overrides})


def stadium(**overrides) -> Scenario:
    """The paper's settings on :data:`STADIUM`, the robot on the straight, no obstacles."""
    base = {
        "name": "stadium",
        "track.control_points": STADIUM,
        "robot.start.arc_length": STRAIGHT_START,
        "obstacles": [],
    }
    base.update(overrides)
    return make_scenario("paper", **base)


def to_world(pose: epuck.Pose, lx: float, ly: float) -> tuple[float, float]:
    """A point given in the robot's frame (x forward, y left) in the world."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return pose.x + c * lx - s * ly, pose.y + s * lx + c * ly


def put_obstacle(world, i: int, x: float, y: float, yaw: float | None = None) -> None:
    """Move obstacle ``i`` to (x, y): the world's record of it and its body in the engine."""
    o = world.obstacles[i]
    o.x, o.y = x, y
    if yaw is not None:
        o.yaw = yaw
    scene.place_obstacle(world.client, world.obstacle_ids[i], o.x, o.y, o.yaw)


def obstacle_ahead(world, i: int, gap: float, lateral: float = 0.0) -> None:
    """Put obstacle ``i`` straight ahead of the robot, ``gap`` metres between the bodies."""
    pose = world.pose
    put_obstacle(world, i, *to_world(pose, TOUCH + gap, lateral), yaw=pose.yaw)


def hold(world) -> Sensing:
    """One control period with both wheels stopped: the robot stays and senses again."""
    return world.step_wheels((0.0, 0.0))


def place_robot(world, pose: epuck.Pose) -> Sensing:
    """Put the robot at a ground pose and sense there (one stopped control period)."""
    world.pose = epuck.Pose(pose.x, pose.y, pose.yaw)
    if world.dynamic:
        epuck.set_pose(world.client, world.robot, world.pose)
    return hold(world)


def road_poses(
    world, n: int, rng: np.random.Generator, heading_sd: float = 0.3, min_gap: float = 0.04
) -> list[epuck.Pose]:
    """``n`` random robot poses on the road, half of them 0.15 .. 0.6 m behind an obstacle.

    Lateral offsets are uniform across the road (edge to edge), headings the road's plus
    Gaussian noise. Poses whose body is within ``min_gap`` of an obstacle's body are drawn
    again (the body cannot overlap another, and the camera inside a red box is tested apart).
    """
    tr = world.track
    poses: list[epuck.Pose] = []
    while len(poses) < n:
        if len(poses) % 2 and world.obstacles:
            o = world.obstacles[int(rng.integers(len(world.obstacles)))]
            s = o.arc_length - rng.uniform(0.15, 0.6)
        else:
            s = rng.uniform(0.0, tr.length)
        x, y, h = tr.pose_at(s, rng.uniform(-tr.half_width, tr.half_width))
        yaw = h + rng.normal(0.0, heading_sd)
        gaps = [math.hypot(o.x - x, o.y - y) - TOUCH for o in world.obstacles]
        if min(gaps, default=math.inf) < min_gap:
            continue
        poses.append(epuck.Pose(x, y, math.atan2(math.sin(yaw), math.cos(yaw))))
    return poses


def wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
