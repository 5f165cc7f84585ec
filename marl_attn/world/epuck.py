"""The E-puck: its dimensions and motor actions (the one home of the robot's constants), its
body in PyBullet and its two ways of moving.

Numbers from the E-puck's Webots model (``E-puck.proto``): body cylinder r = 0.037 m,
h = 0.045 m; skid box 0.05 x 0.04 x 0.01 m; wheels r = 0.020 m, 0.005 m thick, 0.052 m apart,
hinged at z = 0.02 m; mass 0.15 kg with the centre of mass 0.015 m above the ground.

The PyBullet base frame sits at the centre of mass, so a ground pose (x, y, yaw) is the base
position less ``COM_HEIGHT`` in z. ``kinematic`` drive integrates the differential-drive
kinematics exactly over a control period and sets the pose; ``dynamic`` drive runs the wheel
joints under velocity control at the physics step. The module does not import PyBullet: the
body is built through the client it is given, so the scenario checks can use the constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

BODY_RADIUS = 0.037  # [m]
BODY_HEIGHT = 0.045  # [m]
BODY_Z = 0.025  # [m] centre of the body cylinder above the ground
WHEEL_RADIUS = 0.020  # [m]
WHEEL_WIDTH = 0.005  # [m]
AXLE = 0.052  # [m] between the wheel centres
MAX_WHEEL_SPEED = 6.28  # [rad/s] e-puck v1
WHEEL_Z = 0.020  # [m] hinge height
MASS = 0.15  # [kg] whole robot
WHEEL_MASS = 0.005  # [kg] each
COM_HEIGHT = 0.015  # [m]
MOTOR_FORCE = 0.05  # [N m] wheel motor limit in dynamic drive

# The motor actions, in the paper's key order (up arrow, left, right, m, s); their wheel speeds
# are scenario fields (``robot.motor_actions``).
MOTOR_ACTIONS = ("fast", "left", "right", "medium", "slow")

GREY = (0.55, 0.55, 0.6, 1.0)
DARK = (0.1, 0.1, 0.1, 1.0)


@dataclass
class Pose:
    """A ground pose: position [m] of the point under the axle centre, heading [rad]."""

    x: float
    y: float
    yaw: float


def body_velocity(wheels: tuple[float, float]) -> tuple[float, float]:
    """(linear [m/s], angular [rad/s]) from (left, right) wheel speeds [rad/s]."""
    wl, wr = wheels
    return WHEEL_RADIUS * (wl + wr) / 2.0, WHEEL_RADIUS * (wr - wl) / AXLE


def integrate(pose: Pose, wheels: tuple[float, float], dt: float) -> Pose:
    """The exact pose after ``dt`` seconds at constant wheel speeds (an arc or a line)."""
    v, w = body_velocity(wheels)
    if abs(w) < 1e-9:
        return Pose(
            pose.x + v * dt * math.cos(pose.yaw), pose.y + v * dt * math.sin(pose.yaw), pose.yaw
        )
    yaw1 = pose.yaw + w * dt
    r = v / w
    return Pose(
        pose.x + r * (math.sin(yaw1) - math.sin(pose.yaw)),
        pose.y - r * (math.cos(yaw1) - math.cos(pose.yaw)),
        math.atan2(math.sin(yaw1), math.cos(yaw1)),
    )


def create_epuck(client, pose: Pose, rgba=GREY) -> int:
    """Build the E-puck in ``client`` (a BulletClient) and return its body id.

    Base: the body cylinder and the skid as one compound; links 0 and 1: left and right
    wheels, revolute about the robot's y axis.
    """
    zc = -COM_HEIGHT  # ground level in the base frame
    base_col = client.createCollisionShapeArray(
        shapeTypes=[client.GEOM_CYLINDER, client.GEOM_BOX],
        radii=[BODY_RADIUS, 0.0],
        lengths=[BODY_HEIGHT, 0.0],
        halfExtents=[[0, 0, 0], [0.025, 0.02, 0.005]],
        collisionFramePositions=[[0, 0, zc + BODY_Z], [0, 0, zc + 0.0051]],
    )
    base_vis = client.createVisualShape(
        client.GEOM_CYLINDER,
        radius=BODY_RADIUS,
        length=BODY_HEIGHT,
        rgbaColor=rgba,
        visualFramePosition=[0, 0, zc + BODY_Z],
    )
    wheel_orn = client.getQuaternionFromEuler([math.pi / 2, 0, 0])
    wheel_col = client.createCollisionShape(
        client.GEOM_CYLINDER,
        radius=WHEEL_RADIUS,
        height=WHEEL_WIDTH,
        collisionFrameOrientation=wheel_orn,
    )
    wheel_vis = client.createVisualShape(
        client.GEOM_CYLINDER,
        radius=WHEEL_RADIUS,
        length=WHEEL_WIDTH,
        rgbaColor=DARK,
        visualFrameOrientation=wheel_orn,
    )
    hinge = zc + WHEEL_Z
    body = client.createMultiBody(
        baseMass=MASS - 2 * WHEEL_MASS,
        baseCollisionShapeIndex=base_col,
        baseVisualShapeIndex=base_vis,
        basePosition=[pose.x, pose.y, COM_HEIGHT],
        baseOrientation=client.getQuaternionFromEuler([0, 0, pose.yaw]),
        linkMasses=[WHEEL_MASS, WHEEL_MASS],
        linkCollisionShapeIndices=[wheel_col, wheel_col],
        linkVisualShapeIndices=[wheel_vis, wheel_vis],
        linkPositions=[[0, AXLE / 2, hinge], [0, -AXLE / 2, hinge]],
        linkOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkInertialFramePositions=[[0, 0, 0], [0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkParentIndices=[0, 0],
        linkJointTypes=[client.JOINT_REVOLUTE, client.JOINT_REVOLUTE],
        linkJointAxis=[[0, 1, 0], [0, 1, 0]],
    )
    # The skid slides; the wheels grip.
    client.changeDynamics(body, -1, lateralFriction=0.0, rollingFriction=0.0, spinningFriction=0.0)
    for link in (0, 1):
        client.changeDynamics(body, link, lateralFriction=1.0, rollingFriction=0.0)
        client.setJointMotorControl2(
            body, link, client.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0
        )
    return body


def set_pose(client, body: int, pose: Pose) -> None:
    """Place the robot at a ground pose (and stop it)."""
    client.resetBasePositionAndOrientation(
        body, [pose.x, pose.y, COM_HEIGHT], client.getQuaternionFromEuler([0, 0, pose.yaw])
    )
    client.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])


def get_pose(client, body: int) -> Pose:
    """The robot's ground pose from the engine."""
    pos, orn = client.getBasePositionAndOrientation(body)
    x, y, z, w = orn
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return Pose(pos[0], pos[1], yaw)


def drive_wheels(client, body: int, wheels: tuple[float, float]) -> None:
    """Dynamic drive: velocity-control the wheel joints (left link 0, right link 1).

    The joint axis is +y, so a positive joint speed rolls the wheel forwards.
    """
    wl, wr = wheels
    client.setJointMotorControlArray(
        body,
        [0, 1],
        client.VELOCITY_CONTROL,
        targetVelocities=[wl, wr],
        forces=[MOTOR_FORCE, MOTOR_FORCE],
    )
