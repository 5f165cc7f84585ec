"""The driving task: motor actions, the motor reward, perceptual costs, situations, episode ends.

The motor reward is the paper's (section IV), at most 0, by priority:

1. a collision is punished whatever else (``reward.collision``);
2. else being out of the road boundary, by the fraction of the footprint outside
   (``reward.off_road`` x fraction);
3. else a bad view of the road: the ``reward.bad_view_region`` region sees less than
   ``reward.bad_view_min_road`` of road and line together (``reward.bad_view``);
4. else an inappropriate speed: ``reward.speed`` x (v_max - v) / v_max, v the forward speed of
   the executed action and v_max the maximum allowed (the ``fast`` action's speed by default);
5. else 0.

Perceptual costs: consulting an LDE costs ``perception.costs[lde]`` (the paper: IR -0.5; LN,
RN, LF, RF -2; MN, MF -1.5). Situation labels (for metrics and the attention analysis):
``obstacle_near_left/ahead/right`` when another robot is within ``labels.obstacle_near``
metres on that side, else ``curve_left/right`` when the road ahead bends more than
``labels.curve`` (1/m), else ``free_road``.
"""

from __future__ import annotations

from dataclasses import dataclass

from marl_attn.world.epuck import WHEEL_RADIUS

LDES = ("lde_mn", "lde_ln", "lde_rn", "lde_mf", "lde_lf", "lde_rf", "lde_ir")
VISION_LDES = LDES[:6]
SITUATIONS = (
    "free_road",
    "curve_left",
    "curve_right",
    "obstacle_near_left",
    "obstacle_near_ahead",
    "obstacle_near_right",
)
REWARD_REASONS = ("collision", "off_road", "bad_view", "speed", "none")


def wheel_speed_to_linear(wheels: tuple[float, float]) -> float:
    """[m/s] forward speed of the body for (left, right) wheel speeds [rad/s]."""
    return WHEEL_RADIUS * (wheels[0] + wheels[1]) / 2.0


@dataclass(frozen=True)
class MotorReward:
    value: float
    reason: str  # one of REWARD_REASONS


class Task:
    """The task's numbers from a scenario, and the functions that use them."""

    def __init__(self, scenario):
        self.reward = scenario.reward
        self.perception = scenario.perception
        self.episode = scenario.episode
        self.labels = scenario.labels
        fast = scenario.robot.motor_actions.fast
        self.max_speed = (
            self.reward.max_speed
            if self.reward.max_speed is not None
            else wheel_speed_to_linear(fast)
        )
        from marl_attn.world.camera import REGIONS

        self._view_region = REGIONS.index(self.reward.bad_view_region)
        self.costs = tuple(getattr(self.perception.costs, lde[4:]) for lde in LDES)

    def motor_reward(self, truth, regions) -> MotorReward:
        """The motor reward after a control period from the ground truth and region fractions."""
        r = self.reward
        if truth.collision:
            return MotorReward(r.collision, "collision")
        outside = 1.0 - truth.footprint_on_road
        if outside > 1e-9:
            return MotorReward(r.off_road * outside, "off_road")
        view = regions[self._view_region]
        if view[0] + view[1] < r.bad_view_min_road:
            return MotorReward(r.bad_view, "bad_view")
        if self.max_speed > 0:
            gap = abs(self.max_speed - truth.speed) / self.max_speed
            if gap > 1e-9:
                return MotorReward(r.speed * gap, "speed")
        return MotorReward(0.0, "none")

    def perceptual_cost(self, lde_index: int) -> float:
        """The (<= 0) cost of consulting LDE ``lde_index`` (0 MN .. 6 IR)."""
        return self.costs[lde_index]

    def situation(self, truth) -> str:
        """The situation label of a ground-truth state."""
        lab = self.labels
        if truth.nearest_obstacle_gap < lab.obstacle_near and truth.nearest_obstacle_side in (
            "left",
            "ahead",
            "right",
        ):
            return "obstacle_near_" + truth.nearest_obstacle_side
        if truth.curvature_ahead > lab.curve:
            return "curve_left"
        if truth.curvature_ahead < -lab.curve:
            return "curve_right"
        return "free_road"


#: The reasons an episode ends (``EpisodeEnd.update``'s, infos' ``end``).
END_COLLISION, END_OFF_ROAD, END_LAPS, END_MAX_STEPS = (
    "collision", "off_road", "laps", "max_motor_steps",
)  # fmt: skip
#: The episode ends that are failures.
FAILURE_ENDS = (END_COLLISION, END_OFF_ROAD)


class EpisodeEnd:
    """Tracks one episode's motor steps and says when it ends.

    Terminations: a collision (when ``episode.terminate_on_collision``), the footprint below
    ``episode.off_road_fraction`` for more than ``episode.max_off_road_steps`` motor steps in
    a row, ``episode.laps`` laps done. Truncation: ``episode.max_motor_steps`` motor steps.
    """

    def __init__(self, episode):
        self.cfg = episode
        self.reset()

    def reset(self) -> None:
        self.motor_steps = 0
        self.off_road_run = 0

    def update(self, truth) -> tuple[bool, bool, str]:
        """After a motor step: (terminated, truncated, reason or '')."""
        cfg = self.cfg
        self.motor_steps += 1
        if truth.footprint_on_road < cfg.off_road_fraction:
            self.off_road_run += 1
        else:
            self.off_road_run = 0
        if truth.collision and cfg.terminate_on_collision:
            return True, False, END_COLLISION
        if self.off_road_run > cfg.max_off_road_steps:
            return True, False, END_OFF_ROAD
        if cfg.laps > 0 and truth.laps >= cfg.laps:
            return True, False, END_LAPS
        if self.motor_steps >= cfg.max_motor_steps:
            return False, True, END_MAX_STEPS
        return False, False, ""
