"""What the world reports each control period: the robot's senses and the ground truth.

Plain slotted records (not frozen: building a frozen one costs a step several microseconds);
the world makes a new one every control period and never changes one it has handed out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(slots=True)
class Sensing:
    """What the robot's sensors read.

    ``regions``: (6, 4) fractions of road, line, obstacle, grass in the regions MN, LN, RN,
    MF, LF, RF. ``ir_raw``: (8,) readings of ps0..ps7 in 0..4095; ``ir``: the same / 4095.
    ``classes``: the (H, W) class map the regions were counted from.
    """

    regions: np.ndarray
    ir_raw: np.ndarray
    ir: np.ndarray
    classes: np.ndarray


@dataclass(slots=True)
class GroundTruth:
    """The true state of the robot and its surroundings after a control period.

    Units: metres, radians, seconds. Lateral offsets and curvatures are signed, + to the left.
    ``nearest_obstacle_gap`` is the distance between the bodies (centre distance less two body
    radii; inf without obstacles); ``nearest_obstacle_side`` is where it lies seen from the
    robot: ``left``, ``ahead``, ``right`` or ``behind`` (``none`` without obstacles).
    """

    x: float
    y: float
    yaw: float
    speed: float  # [m/s] forward speed commanded over the last control period
    turn_rate: float  # [rad/s]
    wheels: tuple[float, float]  # [rad/s] (left, right) of the last control period
    footprint_on_road: float  # fraction of the body's footprint within the road boundary
    collision: bool  # the body touched another robot during the last control period
    collided_with: int  # index of that obstacle, -1 if none
    arc_length: float  # [m] of the nearest centre-line point
    lateral: float  # [m] from the centre line
    lane: int  # 0 right, 1 left; -1 when off the road
    heading_error: float  # [rad] robot heading less the road's, in (-pi, pi]
    curvature: float  # [1/m] of the road at the robot
    curvature_ahead: float  # [1/m] mean over the next ``lookahead`` metres
    laps: float  # lap progress since reset (negative when driving backwards)
    nearest_obstacle_gap: float
    nearest_obstacle_side: str
    nearest_obstacle_bearing: float  # [rad] in the robot frame, + left
    nearest_obstacle_index: int  # -1 if none
    obstacles: tuple  # ((arc length, lateral, speed), ...) of every other robot
    steps: int  # world steps (control periods, or consultation latencies) since reset
    time: float  # [s] since reset
