"""The world: one PyBullet client holding the road, the E-puck and the other robots.

``World(scenario, seed)`` builds everything; ``reset()`` puts the robot at its start pose;
``step(motor_action)`` holds one of the scenario's five wheel-speed pairs for one control
period and returns the new :class:`Sensing`; ``truth`` is the :class:`GroundTruth` after it.
Each World owns its own ``BulletClient``, so several live in one process; ``close()`` frees
it. Nothing here knows of agents, rewards or learning.
"""

from __future__ import annotations

import math

import numpy as np

from marl_attn.world import bullet, epuck, scene
from marl_attn.world.bullet import pybullet as p
from marl_attn.world.camera import AnalyticRenderer, CameraModel, PyBulletRenderer
from marl_attn.world.ir import MAX_RAW, RANGE, SENSOR_REACH, IRSensors
from marl_attn.world.obstacles import from_scenario
from marl_attn.world.records import GroundTruth, Sensing
from marl_attn.world.track import Track, TrackSpec

_INV_RAW = 1.0 / MAX_RAW
_IR_REACH = SENSOR_REACH + RANGE + epuck.BODY_RADIUS  # [m] beyond it no ray meets a body
LOOKAHEAD = 0.3  # [m] of road over which ``curvature_ahead`` is averaged
CONTACT_MARGIN = 0.004  # [m] bodies closer than this are checked for contact
_FOOTPRINT = np.array(
    [
        (r * math.cos(a), r * math.sin(a))
        for r in np.linspace(0.0, epuck.BODY_RADIUS, 5)[1:]
        for a in np.linspace(0, 2 * math.pi, int(8 * r / epuck.BODY_RADIUS) * 3, endpoint=False)
    ]
    + [(0.0, 0.0)]
)


class World:
    """The simulated testbed of the paper: an E-puck on a two-lane road among other E-pucks."""

    def __init__(self, scenario, seed: int | None = None, gui: bool = False):
        """``scenario``: a :class:`marl_attn.scenario.Scenario`; ``seed`` overrides its seed."""
        self.scenario = scenario
        self.track = Track(TrackSpec.from_model(scenario.track))
        self.actions = scenario.robot.motor_actions.as_list()
        self.dt = scenario.physics.control_period
        self.dynamic = scenario.physics.drive == "dynamic"
        self.client = bullet.connect(gui)
        self._open = True
        c = self.client
        if gui:
            c.configureDebugVisualizer(p.COV_ENABLE_GUI, 0)
        c.setGravity(0, 0, -9.81)
        c.setTimeStep(scenario.physics.time_step)
        self.ground, self.plane = scene.build_ground(c, self.track)
        start = scenario.robot.start
        x, y, h = self.track.pose_at(start.arc_length, self.track.lane_offset(start.lane))
        self._start = epuck.Pose(x, y, h + start.heading)
        self.robot = epuck.create_epuck(c, self._start)
        self.obstacles = from_scenario(scenario.obstacles, self.track)
        self.obstacle_ids = [
            scene.create_obstacle(c, o.x, o.y, o.yaw, o.half_size, o.height) for o in self.obstacles
        ]
        self.camera = CameraModel(scenario.camera)
        if scenario.camera.renderer == "pybullet":
            self.renderer = PyBulletRenderer(self.camera, c)
        else:
            self.renderer = AnalyticRenderer(self.camera, self.track)
        self.rng = np.random.default_rng(scenario.seed if seed is None else seed)
        self.ir = IRSensors(c, self.robot, scenario.robot.ir_noise, self.rng)
        self.ir.cylinders = {oid: epuck.BODY_RADIUS for oid in self.obstacle_ids}
        self.reset(seed)

    # -- episode -----------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Sensing:
        """Robot and obstacles back to their start; returns the first sensing."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            self.ir.rng = self.rng
        self.pose = self._start_pose()
        epuck.set_pose(self.client, self.robot, self.pose)
        self._synced = True
        for j in (0, 1):
            self.client.resetJointState(self.robot, j, 0.0, 0.0)
        self.obstacles = from_scenario(self.scenario.obstacles, self.track)
        for o, oid in zip(self.obstacles, self.obstacle_ids, strict=True):
            scene.place_obstacle(self.client, oid, o.x, o.y, o.yaw)
        self.wheels = self.actions[
            ("fast", "left", "right", "medium", "slow").index(self.scenario.robot.initial_action)
        ]
        self.steps = 0
        self.time = 0.0
        self._progress = 0.0
        self._proj = self.track.project(self.pose.x, self.pose.y)
        self._collision, self._collided_with = False, -1
        return self._observe()

    def _start_pose(self) -> epuck.Pose:
        """The scenario's start pose, moved by ``robot.start.jitter`` (drawn from ``rng``)."""
        start = self.scenario.robot.start
        j = start.jitter
        if j.arc_length == 0.0 and j.lateral == 0.0 and j.heading == 0.0:
            return epuck.Pose(self._start.x, self._start.y, self._start.yaw)
        da, dl, dh = self.rng.uniform(-1.0, 1.0, 3) * (j.arc_length, j.lateral, j.heading)
        lateral = self.track.lane_offset(start.lane) + dl
        x, y, h = self.track.pose_at(start.arc_length + da, lateral)
        return epuck.Pose(x, y, float(h + start.heading + dh))

    def step(self, motor_action: int) -> Sensing:
        """Hold motor action ``motor_action`` (0 fast, 1 left, 2 right, 3 medium, 4 slow)."""
        if not 0 <= int(motor_action) < len(self.actions):
            raise ValueError(
                f"motor_action {motor_action!r} is not one of 0..{len(self.actions) - 1}"
            )
        return self.step_wheels(self.actions[int(motor_action)])

    def step_wheels(self, wheels: tuple[float, float]) -> Sensing:
        """Hold (left, right) wheel speeds [rad/s] for one control period."""
        return self.hold(self.dt, wheels)

    def hold(self, duration: float, wheels: tuple[float, float] | None = None) -> Sensing:
        """Hold ``wheels`` (default: the current ones) for ``duration`` seconds, a whole number
        of physics steps, and sense; counts as one step of the world."""
        self._check_open()
        if wheels is not None:
            self.wheels = (float(wheels[0]), float(wheels[1]))
        for o, oid in zip(self.obstacles, self.obstacle_ids, strict=True):
            if o.advance(self.track, duration):
                scene.place_obstacle(self.client, oid, o.x, o.y, o.yaw)
        dists = None
        if self.dynamic:
            n = max(1, round(duration / self.scenario.physics.time_step))
            self._collision, self._collided_with = self._step_dynamic(n)
        else:
            self._collision, self._collided_with, dists = self._step_kinematic(duration)
        self.steps += 1
        self.time += duration
        return self._observe(dists)

    def _step_kinematic(self, duration: float) -> tuple[bool, int, list[float] | None]:
        """(collision, obstacle index, centre distances at the new pose or None)."""
        new = epuck.integrate(self.pose, self.wheels, duration)
        dists = [math.hypot(o.x - new.x, o.y - new.y) for o in self.obstacles]
        hit = self._contact(new, dists)
        if hit < 0:
            self.pose = new  # the engine's copy is set lazily, by sync(), when it is needed
            self._synced = False
            return False, -1, dists
        # Blocked: a robot cannot drive through another; it stays where it was.
        self._synced = False
        self.sync()
        return True, hit, None

    def sync(self) -> None:
        """Put the engine's robot at the kinematic pose (rays, rendering and contacts need it)."""
        if not self._synced and not self.dynamic:
            epuck.set_pose(self.client, self.robot, self.pose)
        self._synced = True

    def _step_dynamic(self, substeps: int) -> tuple[bool, int]:
        c = self.client
        hit = -1
        for _ in range(substeps):
            epuck.drive_wheels(c, self.robot, self.wheels)
            c.stepSimulation()
            if hit < 0:
                for i, oid in enumerate(self.obstacle_ids):
                    if c.getContactPoints(self.robot, oid):
                        hit = i
                        break
        self.pose = epuck.get_pose(c, self.robot)
        return hit >= 0, hit

    def _contact(self, pose: epuck.Pose, dists: list[float]) -> int:
        """Index of an obstacle the robot touches at ``pose``, or -1 (engine contact test);
        ``dists``: the obstacles' centre distances from ``pose``."""
        reach = 2 * epuck.BODY_RADIUS + CONTACT_MARGIN
        near = [i for i, d in enumerate(dists) if d < reach]
        if not near:
            return -1
        epuck.set_pose(self.client, self.robot, pose)
        self._synced = False
        self.client.performCollisionDetection()
        for i in near:
            for cp in self.client.getContactPoints(self.robot, self.obstacle_ids[i]):
                if cp[8] <= 0.0:
                    return i
        return -1

    # -- sensing -----------------------------------------------------------------------
    def _observe(self, dists: list[float] | None = None) -> Sensing:
        """Sense at the current pose; ``dists``: the obstacles' centre distances, if known."""
        x, y, yaw = self.pose.x, self.pose.y, self.pose.yaw
        boxes = self.obstacles  # each has x, y, yaw, half_size, height
        if isinstance(self.renderer, PyBulletRenderer):
            self.sync()
        classes = self.renderer.render(x, y, yaw, boxes)
        # A ray cannot reach a body farther than its range: cast only when one is that close.
        if dists is None:
            dists = [math.hypot(o.x - x, o.y - y) for o in self.obstacles]
        cast = bool(dists) and min(dists) < _IR_REACH
        if cast:
            self.sync()
        raw = self.ir.read(x, y, yaw, cast=cast)
        self.sensing = Sensing(self.camera.region_fractions(classes), raw, raw * _INV_RAW, classes)
        self._update_truth(dists)
        return self.sensing

    def sense(self) -> Sensing:
        """The sensing of the current state (as returned by the last reset or step)."""
        return self.sensing

    def _update_truth(self, dists: list[float]) -> None:
        """The ground truth after a step; ``dists``: centre distances to the obstacles."""
        x, y, yaw = self.pose.x, self.pose.y, self.pose.yaw
        tr = self.track
        prev = self._proj
        v, w = epuck.body_velocity(self.wheels)
        # Start the local search where the robot should be now: fewer samples to walk.
        ahead = int(v * self.dt * math.cos(prev.heading - yaw) / tr.step) if self.steps else 0
        proj = tr.project(x, y, hint=prev.index + ahead)
        ds = (proj.arc_length - prev.arc_length + tr.length / 2) % tr.length - tr.length / 2
        self._progress += ds
        self._proj = proj
        hw = tr.half_width
        # Every footprint point lies within |lateral| + r of the centre line and at least
        # |lateral| - r from it: wholly inside or outside needs no raster look-up.
        r = epuck.BODY_RADIUS
        if abs(proj.lateral) + r <= hw:
            on_road = 1.0
        elif abs(proj.lateral) - r > hw:
            on_road = 0.0
        else:
            c, s = math.cos(yaw), math.sin(yaw)
            on_road = tr.inside_fraction(_FOOTPRINT @ np.array([[c, s], [-s, c]]) + (x, y))
        lane = -1 if abs(proj.lateral) > hw else (0 if proj.lateral < 0 else 1)
        gap, side, bearing, idx = math.inf, "none", 0.0, -1
        if dists:
            idx = dists.index(min(dists))
            o = self.obstacles[idx]
            gap = dists[idx] - 2 * epuck.BODY_RADIUS
            bearing = _wrap(math.atan2(o.y - y, o.x - x) - yaw)
            side = _side(bearing)
        # Positional, in the order of the fields (keywords cost a step about half a microsecond).
        self.truth = GroundTruth(
            x,
            y,
            yaw,
            v,  # speed
            w,  # turn_rate
            self.wheels,
            on_road,  # footprint_on_road
            self._collision,
            self._collided_with,
            float(proj.arc_length),
            float(proj.lateral),
            lane,
            _wrap(yaw - proj.heading),  # heading_error
            proj.curvature,
            tr.curvature_ahead(proj.arc_length, LOOKAHEAD),
            self._progress / tr.length,  # laps
            gap,  # nearest_obstacle_gap
            side,  # nearest_obstacle_side
            bearing,  # nearest_obstacle_bearing
            idx,  # nearest_obstacle_index
            tuple([(o.arc_length, o.lateral, o.speed) for o in self.obstacles]),
            self.steps,
            self.time,
        )

    # -- lifetime ----------------------------------------------------------------------
    def _check_open(self) -> None:
        if not self._open:
            raise RuntimeError("this World is closed")

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self._open:
            self._open = False
            try:
                self.client.disconnect()
            except p.error:
                pass

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


_AHEAD, _BEHIND = math.radians(20), math.radians(110)


def _side(bearing: float) -> str:
    """left / ahead / right / behind from a bearing in the robot frame."""
    if abs(bearing) <= _AHEAD:
        return "ahead"
    if abs(bearing) >= _BEHIND:
        return "behind"
    return "left" if bearing > 0 else "right"
