"""Advisors: drivers that choose motor actions from privileged information.

An advisor is any callable ``advisor(truth, sensing) -> motor action`` (0 fast, 1 left,
2 right, 3 medium, 4 slow) with an optional ``name``. :class:`ScriptedAdvisor` is the
default phase-1 driver: an expert on ground truth and the track's geometry.
"""

from __future__ import annotations

import math

from marl_attn.world.epuck import BODY_RADIUS, Pose, integrate
from marl_attn.world.track import Track


class ScriptedAdvisor:
    """An expert driver on ground truth: keeps right, overtakes on the left.

    Each control period it tries the five motor actions one period ahead (exact kinematics)
    and picks the one whose resulting heading best points at a pure-pursuit target on its
    lane's centre ``lookahead`` metres down the road, preferring speed. It keeps the right
    lane (lane 0); when another robot is within ``pass_distance`` metres ahead in its lane it
    moves to the left lane if that lane is clear there, and back right once it has passed by
    ``return_gap``; if both lanes are blocked it slows down. A rule the camera can read
    (keep right, pass left) makes its demonstration learnable (reference/learner.md).
    """

    name = "scripted"

    def __init__(
        self,
        track: Track,
        motor_actions: list[tuple[float, float]],
        control_period: float,
        lookahead: float = 0.12,
        pass_distance: float = 0.45,
        return_gap: float = 0.15,
        speed_weight: float = 0.6,
    ):
        self.track = track
        self.actions = motor_actions
        self.dt = control_period
        self.lookahead = lookahead
        self.pass_distance = pass_distance
        self.return_gap = return_gap
        self.speed_weight = speed_weight
        self.vmax = max(abs(0.02 * (wl + wr) / 2) for wl, wr in motor_actions)
        self.lane = 0

    @classmethod
    def for_world(cls, world, **kw) -> ScriptedAdvisor:
        return cls(world.track, world.actions, world.dt, **kw)

    def reset(self) -> None:
        self.lane = 0

    # -- lanes ---------------------------------------------------------------------------
    def _ahead(self, truth, lane: int, behind: float, ahead: float) -> float:
        """Distance along the road to the nearest robot in ``lane`` within [-behind, ahead]."""
        tr = self.track
        lo = tr.lane_offset(lane)
        best = math.inf
        for arc, lateral, _ in truth.obstacles:
            if abs(lateral - lo) > tr.spec.lane_width / 2 + BODY_RADIUS:
                continue
            d = (arc - truth.arc_length + tr.length / 2) % tr.length - tr.length / 2
            if -behind <= d <= ahead and d < best:
                best = d
        return best

    def _choose_lane(self, truth) -> tuple[int, bool]:
        """(target lane, slow down)."""
        blocked_right = self._ahead(truth, 0, self.return_gap, self.pass_distance) < math.inf
        left_busy = self._ahead(truth, 1, self.return_gap + 0.1, self.pass_distance + 0.1)
        if self.lane == 0 and blocked_right:
            if left_busy == math.inf:
                self.lane = 1
            else:
                return 0, self._ahead(truth, 0, 0.0, 0.25) < math.inf
        elif self.lane == 1:
            if not blocked_right:
                self.lane = 0
            elif left_busy < 0.25:
                return 1, True
        return self.lane, False

    # -- acting --------------------------------------------------------------------------
    def __call__(self, truth, sensing=None) -> int:
        lane, slow = self._choose_lane(truth)
        tr = self.track
        target_lat = tr.lane_offset(lane)
        pose = Pose(truth.x, truth.y, truth.yaw)
        tx, ty, _ = tr.pose_at(truth.arc_length + self.lookahead + 0.03, target_lat)
        best, best_cost = 0, math.inf
        for a, wheels in enumerate(self.actions):
            nxt = integrate(pose, wheels, self.dt)
            want = math.atan2(ty - nxt.y, tx - nxt.x)
            err = (nxt.yaw - want + math.pi) % (2 * math.pi) - math.pi
            v = 0.02 * (wheels[0] + wheels[1]) / 2
            cost = err * err - self.speed_weight * 0.1 * v / self.vmax
            if slow:
                cost += 0.2 * v / self.vmax
            if cost < best_cost:
                best, best_cost = a, cost
        return best
