"""Scenario files: YAML -> a validated, frozen :class:`Scenario`.

The learning sections (``learner``, ``phases``) live in :mod:`marl_attn.scenario.recipe`,
the base model and :class:`ScenarioError` in :mod:`marl_attn.scenario.base`; all are
importable from here.

A scenario describes the road, the robot, its camera, the other robots (obstacles), the
physics and the seed. Every field has a unit and a default; unknown keys are rejected.
``load_scenario("paper")`` loads a bundled scenario by name, ``load_scenario(path)`` a file.
Every problem in a file is reported as one line naming the file, the field path, what is
wrong and the value given, collected in a :class:`ScenarioError`.

The geometric checks (a self-intersecting road, a curve tighter than the robot can follow,
an obstacle off the road or on top of the robot) live in :mod:`marl_attn.scenario.checks`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from marl_attn.scenario.base import _Model
from marl_attn.scenario.recipe import (
    BaselineRecipe,
    LdeName,
    Learner,
    Phases,
    set_dotted,
)
from marl_attn.world.epuck import BODY_RADIUS, MAX_WHEEL_SPEED, MOTOR_ACTIONS

if TYPE_CHECKING:
    pass


MIN_TIME_STEP = 0.0005  # [s] 2 kHz: at most 4,000 physics steps a motor action of 2 s
Point2 = tuple[float, float]
WheelSpeeds = Annotated[
    tuple[
        Annotated[float, Field(ge=-MAX_WHEEL_SPEED, le=MAX_WHEEL_SPEED)],
        Annotated[float, Field(ge=-MAX_WHEEL_SPEED, le=MAX_WHEEL_SPEED)],
    ],
    Field(description="[rad/s] (left wheel, right wheel), each within +-6.28"),
]


class Markers(_Model):
    """Blue boundary markers beside the road (seen by the camera, left out of the state)."""

    enabled: bool = Field(True, description="draw the markers")
    spacing: float = Field(0.40, gt=0.0, description="[m] arc length between markers")
    size: float = Field(0.03, gt=0.0, le=0.2, description="[m] side of the square marker")
    gap: float = Field(
        0.02, ge=0.0, description="[m] from the outer edge of the edge line to the marker"
    )


class Track(_Model):
    """A closed two-lane road whose centre line is a smooth periodic spline through points."""

    control_points: list[Point2] = Field(
        ...,
        min_length=4,
        description="[m] (x, y) points the closed centre line passes through, in driving order",
    )
    lanes: Literal[2] = Field(2, description="number of lanes (the paper's road has two)")
    lane_width: float = Field(0.11, gt=0.0, le=1.0, description="[m] width of one lane")
    line_width: float = Field(
        0.012, gt=0.0, le=0.05, description="[m] width of the white edge and centre lines"
    )
    centre_line: Literal["solid", "dashed"] = Field(
        "dashed", description="the white line between the two lanes"
    )
    dash_length: float = Field(0.05, gt=0.0, description="[m] length of a centre-line dash")
    dash_gap: float = Field(0.05, gt=0.0, description="[m] gap between centre-line dashes")
    markers: Markers = Field(default_factory=Markers, description="blue boundary markers")
    margin: float = Field(
        1.0, ge=0.2, le=5.0, description="[m] grass around the road's bounding box"
    )
    resolution: float = Field(
        0.0025, ge=0.0005, le=0.02, description="[m] cell size of the ground-class raster"
    )

    @property
    def half_width(self) -> float:
        """[m] from the centre line to the outer edge of an edge line."""
        return self.lanes * self.lane_width / 2.0

    @field_validator("control_points")
    @classmethod
    def _distinct(cls, pts: list[Point2]) -> list[Point2]:
        for i in range(len(pts)):
            a, b = pts[i], pts[(i + 1) % len(pts)]
            if math.dist(a, b) < 1e-6:
                raise ValueError(f"points {i} and {(i + 1) % len(pts)} coincide at {a}")
        return pts

    @model_validator(mode="after")
    def _wide_enough(self) -> Track:
        if self.lanes * self.lane_width < 2 * BODY_RADIUS:
            raise ValueError(
                f"lane_width {self.lane_width} m makes a road of "
                f"{self.lanes * self.lane_width:.3f} m, narrower than the robot "
                f"({2 * BODY_RADIUS:.3f} m); widen lane_width"
            )
        if self.lane_width < 2 * BODY_RADIUS:
            raise ValueError(
                f"lane_width {self.lane_width} m is narrower than the robot "
                f"({2 * BODY_RADIUS:.3f} m); widen it to at least {2 * BODY_RADIUS:.3f} m"
            )
        if 3 * self.line_width >= self.lane_width:
            raise ValueError(
                f"line_width {self.line_width} m leaves no lane between the lines "
                f"(lane_width {self.lane_width} m); make it under a third of lane_width"
            )
        return self


class StartJitter(_Model):
    """Half-widths of uniform random changes to the start pose, drawn at every reset from the
    episode's seed (all 0: every episode starts at the same pose)."""

    arc_length: float = Field(0.0, ge=0.0, le=2.0, description="[m] along the road")
    lateral: float = Field(0.0, ge=0.0, le=0.03, description="[m] across the lane")
    heading: float = Field(0.0, ge=0.0, le=0.5, description="[rad] from the road's direction")


#: Dotted overrides that start every episode at the scenario's own pose (no jitter).
FIXED_START = {f"robot.start.jitter.{k}": 0.0 for k in StartJitter.model_fields}


class Start(_Model):
    """The robot's start pose: on a lane's centre, heading along the road."""

    arc_length: float = Field(0.0, ge=0.0, description="[m] along the centre line from point 0")
    lane: int = Field(0, ge=0, description="0 is the right lane in the driving direction")
    heading: float = Field(
        0.0, ge=-math.pi, le=math.pi, description="[rad] added to the road's direction"
    )
    jitter: StartJitter = Field(
        default_factory=StartJitter,
        description="random changes of the start pose per episode (evaluation episodes differ)",
    )


class MotorActions(_Model):
    """The five motor actions of the paper as wheel speeds (left, right)."""

    fast: WheelSpeeds = (6.28, 6.28)
    left: WheelSpeeds = (2.5, 5.5)
    right: WheelSpeeds = (5.5, 2.5)
    medium: WheelSpeeds = (4.2, 4.2)
    slow: WheelSpeeds = (2.1, 2.1)

    def as_list(self) -> list[tuple[float, float]]:
        """Wheel speeds in the paper's order: fast, left, right, medium, slow."""
        return [getattr(self, name) for name in MOTOR_ACTIONS]


class Robot(_Model):
    """The learning E-puck."""

    start: Start = Field(default_factory=Start)
    motor_actions: MotorActions = Field(default_factory=MotorActions)
    ir_noise: bool = Field(True, description="Gaussian noise on the IR readings (Webots table)")
    initial_action: Literal["fast", "left", "right", "medium", "slow"] = Field(
        "medium", description="the motor action held before the first one is chosen"
    )


class Camera(_Model):
    """The robot's colour camera and its six regions."""

    width: int = Field(52, ge=6, le=640, description="[px] image width")
    height: int = Field(39, ge=2, le=480, description="[px] image height")
    fov: float = Field(
        0.84, gt=0.05, lt=3.0, description="[rad] horizontal field of view (vertical from aspect)"
    )
    mount: tuple[float, float, float] = Field(
        (0.037, 0.0, 0.028),
        description="[m] lens position on the robot (x forward, y left, z up from the ground); "
        "the Webots x = 0.03 lies inside the body, so the lens sits at the body's rim",
    )
    tilt: float = Field(
        0.36, ge=-0.5, le=1.5, description="[rad] downward tilt of the optical axis"
    )
    near_far_row: int = Field(
        9,
        ge=1,
        description="[px] rows 0 .. near_far_row-1 (top) are the far regions, the rest near",
    )
    near_clip: float = Field(0.0055, gt=0.0, description="[m] nearest distance rendered")
    far_clip: float = Field(3.0, gt=0.1, description="[m] farthest distance rendered")
    renderer: Literal["analytic", "pybullet"] = Field(
        "analytic", description="analytic: numpy ray casting; pybullet: TinyRenderer"
    )

    @model_validator(mode="after")
    def _rows(self) -> Camera:
        if self.near_far_row >= self.height:
            raise ValueError(
                f"near_far_row {self.near_far_row} must be below the image height {self.height}; "
                "lower near_far_row or raise height"
            )
        if self.width < 3:
            raise ValueError(f"width {self.width} px cannot be split into three columns")
        if self.near_clip >= self.far_clip:
            raise ValueError(f"near_clip {self.near_clip} m is not before far_clip {self.far_clip}")
        return self

    @property
    def vertical_fov(self) -> float:
        """[rad] from the horizontal field of view and the aspect ratio."""
        return 2.0 * math.atan(math.tan(self.fov / 2.0) * self.height / self.width)


class Obstacle(_Model):
    """A passive E-puck wearing a red bounding box, on a lane, static or moving along it."""

    arc_length: float = Field(..., ge=0.0, description="[m] along the centre line from point 0")
    lane: int = Field(0, ge=0, description="0 is the right lane in the driving direction")
    offset: float = Field(0.0, description="[m] sideways from the lane centre, + to the left")
    speed: float = Field(
        0.0, ge=0.0, le=0.13, description="[m/s] along its lane in the driving direction"
    )
    box_half_size: float = Field(
        0.07, ge=BODY_RADIUS, le=0.2, description="[m] half side of the red bounding box seen"
    )
    box_height: float = Field(0.05, gt=0.0, le=0.3, description="[m] height of the red box")


class Physics(_Model):
    """How the world advances."""

    drive: Literal["kinematic", "dynamic"] = Field(
        "kinematic",
        description="kinematic: integrate the wheel kinematics and set the pose (fast); "
        "dynamic: wheel joints under velocity control in the physics engine",
    )
    time_step: float = Field(
        1.0 / 240.0,
        ge=MIN_TIME_STEP,
        le=0.05,
        description="[s] physics step, 0.0005 to 0.05 (a smaller one makes a motor step of the "
        "dynamic drive take minutes)",
    )
    control_period: float = Field(
        0.2, gt=0.0, le=2.0, description="[s] one motor action; a whole number of physics steps"
    )

    @model_validator(mode="after")
    def _whole_steps(self) -> Physics:
        n = self.control_period / self.time_step
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"control_period {self.control_period} s is not a whole number of physics "
                f"steps of {self.time_step:.6g} s ({n:.4f} steps); make it a multiple of time_step"
            )
        return self

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.time_step)


LDE_NAMES = ("mn", "ln", "rn", "mf", "lf", "rf", "ir")
RegionName = Literal["MN", "LN", "RN", "MF", "LF", "RF"]


class Reward(_Model):
    """The motor reward (paper section IV): at most 0, by priority (see marl_attn.env.task)."""

    collision: float = Field(-10.0, le=0.0, description="punishment for touching another robot")
    off_road: float = Field(
        -5.0, le=0.0, description="punishment x the fraction of the footprint outside the road"
    )
    bad_view: float = Field(-2.0, le=0.0, description="punishment for a bad view of the road")
    bad_view_region: RegionName = Field(
        "MN", description="the region whose view of the road is judged"
    )
    bad_view_min_road: float = Field(
        0.5, ge=0.0, le=1.0, description="a view is bad below this fraction of road + line"
    )
    speed: float = Field(
        -1.0, le=0.0, description="punishment x (v_max - v) / v_max for an inappropriate speed"
    )
    max_speed: float | None = Field(
        None, gt=0.0, description="[m/s] the maximum allowed speed; default: the fast action's"
    )


class Costs(_Model):
    """Perceptual costs of consulting each LDE (at most 0; the paper's values by default)."""

    mn: float = Field(-1.5, le=0.0, description="middle-near vision")
    ln: float = Field(-2.0, le=0.0, description="left-near vision")
    rn: float = Field(-2.0, le=0.0, description="right-near vision")
    mf: float = Field(-1.5, le=0.0, description="middle-far vision")
    lf: float = Field(-2.0, le=0.0, description="left-far vision")
    rf: float = Field(-2.0, le=0.0, description="right-far vision")
    ir: float = Field(-0.5, le=0.0, description="the eight IR sensors")


class Perception(_Model):
    """Consultations in phase 3 and what the full observer sees."""

    costs: Costs = Field(default_factory=Costs)
    gist: LdeName | list[LdeName] | None = Field(
        "lde_mn",
        description="the default consultation(s) each decision starts with, in this order: one "
        "LDE (the paper's footnote 6: lde_mn), a list of distinct LDEs, or null for none",
    )
    gist_charged: bool = Field(True, description="the gist costs like any other consultation")
    latency: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="[s] the world moves this long per consultation (0: not at all); a whole "
        "number of physics steps",
    )
    full_observer_ir: bool = Field(
        True, description="the full observer sees the IR readings too (false: the paper's eq. 3)"
    )
    average_punishment_unit: float = Field(
        -2.0, le=0.0, description="the paper's footnote 9 unit for the full observer's total"
    )

    @field_validator("gist")
    @classmethod
    def _distinct_gist(cls, v):
        if isinstance(v, list):
            if not v:
                raise ValueError("an empty list: give at least one LDE, or null for no gist")
            twice = sorted({x for x in v if v.count(x) > 1})
            if twice:
                raise ValueError(f"{', '.join(twice)} given more than once")
        return v

    @property
    def gist_ldes(self) -> tuple[str, ...]:
        """The gist as a tuple of LDE ids, in the order they are consulted (empty: none)."""
        if self.gist is None:
            return ()
        return (self.gist,) if isinstance(self.gist, str) else tuple(self.gist)


class Episode(_Model):
    """When an episode ends."""

    terminate_on_collision: bool = Field(True, description="false: a collision only punishes")
    off_road_fraction: float = Field(
        0.5, ge=0.0, le=1.0, description="a motor step counts as off the road below this footprint"
    )
    max_off_road_steps: int = Field(
        10, ge=0, description="terminate after more motor steps off the road in a row"
    )
    laps: float = Field(3.0, ge=0.0, description="terminate after this many laps (0: never)")
    max_motor_steps: int = Field(1500, ge=1, description="truncate after this many motor steps")


class Labels(_Model):
    """Thresholds of the situation labels used by metrics."""

    obstacle_near: float = Field(
        0.25, gt=0.0, description="[m] gap below which another robot is near"
    )
    curve: float = Field(
        1.5, gt=0.0, description="[1/m] mean curvature ahead beyond which the road is a curve"
    )


class Scenario(_Model):
    """A whole scenario: road, robot, camera, obstacles, physics and seed."""

    name: str = Field("unnamed", description="a short name for reports")
    description: str = Field("", description="free text")
    seed: int = Field(0, ge=0, description="seed of every random stream of the world")
    track: Track
    robot: Robot = Field(default_factory=Robot)
    camera: Camera = Field(default_factory=Camera)
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=32)
    physics: Physics = Field(default_factory=Physics)
    reward: Reward = Field(default_factory=Reward)
    perception: Perception = Field(default_factory=Perception)
    episode: Episode = Field(default_factory=Episode)
    labels: Labels = Field(default_factory=Labels)
    learner: Learner = Field(default_factory=Learner)
    phases: Phases = Field(default_factory=Phases)
    baselines: dict[Literal["full_observer"], BaselineRecipe] = Field(
        default_factory=dict,
        description="comparison policies trained with their own recipe in runs of their own "
        "(marl_attn.training.baselines): {full_observer: {name: ..., set: {...}}}",
    )

    def baseline_scenario(self, policy: str) -> Scenario | None:
        """The scenario ``policy``'s own run trains on (its recipe's ``set`` applied, no
        baselines of its own), or None when it has no recipe of its own."""
        recipe = self.baselines.get(policy)
        if recipe is None:
            return None
        data = self.model_dump(mode="json")
        data["baselines"] = {}
        for key, value in recipe.set.items():
            set_dotted(data, key, value)
        return Scenario.model_validate(data)

    @model_validator(mode="after")
    def _baseline_recipes(self) -> Scenario:
        for policy in self.baselines:
            try:
                self.baseline_scenario(policy)
            except ValidationError as err:
                e = err.errors()[0]
                where = ".".join(str(x) for x in e["loc"])
                raise ValueError(
                    f"baselines.{policy}.set makes an invalid scenario: {where}: "
                    + e["msg"].removeprefix("Value error, ")
                ) from None
        return self

    @model_validator(mode="after")
    def _lanes(self) -> Scenario:
        if self.robot.start.lane >= self.track.lanes:
            raise ValueError(
                f"robot.start.lane {self.robot.start.lane} does not exist "
                f"(the road has lanes 0..{self.track.lanes - 1})"
            )
        n = self.perception.latency / self.physics.time_step
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ValueError(
                f"perception.latency {self.perception.latency} s is not a whole number of "
                f"physics steps of {self.physics.time_step} s"
            )
        cap, gist = self.learner.acl.max_consultations, self.perception.gist_ldes
        if cap is not None and cap < len(gist):
            raise ValueError(
                f"learner.acl.max_consultations {cap} is below the gist's {len(gist)} "
                f"consultations ({', '.join(gist)}); raise it or shorten perception.gist"
            )
        if self.learner.acl.prior_power and 3 not in self.phases.advisor_labels:
            raise ValueError(
                f"learner.acl.prior_power {self.learner.acl.prior_power:g} needs the advisor's "
                "labels in phase 3 (phases.advisor_labels: [3]): the ACL counts the label "
                "prior from them"
            )
        return self


