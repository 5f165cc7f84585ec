"""Correctors: advisors that step in during phases 2 and 3 only when they must.

A corrector is any callable ``corrector(truth, sensing, proposed) -> motor action or None``
(see the env's "Corrections"). :class:`ScriptedCorrector` predicts, by the exact kinematics,
where the proposed motor action would take the robot in one control period and offers the
scripted advisor's action instead when holding it for ``horizon`` control periods (1 s by
default) would collide (the gap to another robot's body below ``min_gap``) or leave the road
(the body's edge beyond the road's edge by more than ``max_overhang``); if the advisor's own
action is not safe either, the safest of the five. Otherwise it offers nothing.
"""

from __future__ import annotations

import math

from marl_attn.advisors import ScriptedAdvisor
from marl_attn.world.epuck import BODY_RADIUS, Pose, integrate


class ScriptedCorrector:
    """Steps in before a collision or leaving the road (ground-truth test, documented)."""

    name = "scripted-corrector"

    def __init__(self, advisor: ScriptedAdvisor, min_gap: float = 0.02,
                 max_overhang: float = 0.0, horizon: int = 5):  # fmt: skip
        """``min_gap`` [m]: the smallest body gap to another robot allowed; ``max_overhang`` [m]:
        how far the body may reach past the road's edge; ``horizon``: control periods of the
        proposed action looked ahead."""
        self.advisor = advisor
        self.min_gap, self.max_overhang, self.horizon = min_gap, max_overhang, horizon
        self.interventions = 0

    @classmethod
    def for_world(cls, world, **kw) -> ScriptedCorrector:
        return cls(ScriptedAdvisor.for_world(world), **kw)

    def attach(self, world) -> None:
        if hasattr(self.advisor, "attach"):
            self.advisor.attach(world)

    def reset(self) -> None:
        if hasattr(self.advisor, "reset"):
            self.advisor.reset()

    def clearance(self, truth, action: int) -> float:
        """[m] the worst margin over ``horizon`` periods of holding ``action``: the body gap to
        another robot less ``min_gap``, or the distance of the body's edge inside the road's
        edge plus ``max_overhang``, whichever is smaller (negative: danger)."""
        adv = self.advisor
        pose = Pose(truth.x, truth.y, truth.yaw)
        track = adv.track
        others = [track.pose_at(arc, lat)[:2] for arc, lat, _ in truth.obstacles]
        worst = math.inf
        for _ in range(self.horizon):
            pose = integrate(pose, adv.actions[action], adv.dt)
            lateral = track.project(pose.x, pose.y).lateral
            worst = min(worst, track.half_width + self.max_overhang - abs(lateral) - BODY_RADIUS)
            for ox, oy in others:
                gap = math.hypot(ox - pose.x, oy - pose.y) - 2 * BODY_RADIUS
                worst = min(worst, gap - self.min_gap)
        return worst

    def danger(self, truth, proposed: int) -> bool:
        """Whether holding ``proposed`` for ``horizon`` periods collides or leaves the road."""
        return self.clearance(truth, proposed) < 0.0

    def __call__(self, truth, sensing, proposed: int):
        # Keep the advisor's lane choice current even when it does not step in.
        advised = self.advisor(truth, sensing)
        if not self.danger(truth, int(proposed)):
            return None
        # The advisor's action if it is safe, else the safest of the five.
        if self.clearance(truth, advised) >= 0.0:
            action = advised
        else:
            n = len(self.advisor.actions)
            action = max(range(n), key=lambda a: self.clearance(truth, a))
        if action == proposed:
            return None
        self.interventions += 1
        return action
