"""Correctors: advisors that step in during phases 2 and 3 only when they must.

A corrector is any callable ``corrector(truth, sensing, proposed) -> motor action or None``
(see the env's "Corrections"), with optional ``attach(world)`` and ``reset()`` as an
advisor has. Three kinds:

- :class:`ScriptedCorrector`: the scripted advisor steps in on ground truth, in two cases.
  **Danger**: the exact kinematics predict that holding the proposed motor action for
  ``horizon`` control periods (1 s by default) would collide (the gap to another robot's
  body below ``min_gap``) or leave the road (the body's edge beyond the road's edge by more
  than ``max_overhang``). **In the way**: another robot lies ahead, less than
  ``warn_distance`` of body gap along the road, and overlaps the robot's lateral place on
  the road (centres closer sideways than two body radii plus ``min_gap``): a 1-s look at
  the proposed action alone comes too late there (a slow driver sees 4 cm ahead, and moving
  a lane over takes about 12 cm of road on the tightest turn). In both cases it offers the
  advisor's action, whose own plans look further than one held action.
- :class:`KeyboardCorrector`: a person at the PyBullet GUI holds a key down to step in.
- :class:`marl_attn.advisors.recordings.ReplayCorrector`: recorded corrections, replayed.
"""

from __future__ import annotations

import math

from marl_attn.advisors.keyboard import Keyboard, attach_error
from marl_attn.advisors.scripted import ScriptedAdvisor
from marl_attn.world.epuck import BODY_RADIUS, Pose, integrate


class ScriptedCorrector:
    """Steps in before a collision, leaving the road, or a robot in the way (see the module)."""

    name = "scripted-corrector"

    def __init__(self, advisor: ScriptedAdvisor | None = None, min_gap: float = 0.02,
                 max_overhang: float = 0.0, horizon: int = 5,
                 warn_distance: float = 0.3):  # fmt: skip
        """``advisor``: the driver whose actions it offers (None: a :class:`ScriptedAdvisor`
        made when it is attached to a world); ``min_gap`` [m]: the smallest body gap to
        another robot allowed; ``max_overhang`` [m]: how far the body may reach past the
        road's edge; ``horizon``: control periods of the proposed action looked ahead;
        ``warn_distance`` [m]: the body gap along the road within which a robot ahead in the
        way makes the advisor drive (0: never)."""
        self.advisor = advisor
        self.min_gap, self.max_overhang, self.horizon = min_gap, max_overhang, horizon
        self.warn_distance = warn_distance
        self.interventions = 0

    @classmethod
    def for_world(cls, world, **kw) -> ScriptedCorrector:
        return cls(ScriptedAdvisor.for_world(world), **kw)

    def attach(self, world) -> None:
        if self.advisor is None:
            self.advisor = ScriptedAdvisor.for_world(world)
        elif hasattr(self.advisor, "attach"):
            self.advisor.attach(world)

    def reset(self) -> None:
        if hasattr(self.advisor, "reset"):
            self.advisor.reset()

    def clearance(self, truth, action: int) -> float:
        """[m] the worst margin over ``horizon`` periods of holding ``action``: the body gap to
        another robot less ``min_gap``, or the distance of the body's edge inside the road's
        edge plus ``max_overhang``, whichever is smaller (negative: danger)."""
        adv = self._advisor()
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

    def in_the_way(self, truth) -> bool:
        """Whether another robot ahead, within ``warn_distance`` of body gap along the road,
        overlaps the robot's lateral place on the road."""
        length = self._advisor().track.length
        touch = 2 * BODY_RADIUS
        drift = math.sin(truth.heading_error)
        for arc, lateral, _ in truth.obstacles:
            ahead = (arc - truth.arc_length + length / 2) % length - length / 2
            if not 0.0 < ahead - touch < self.warn_distance:
                continue
            there = truth.lateral + drift * ahead  # where its heading takes it
            if min(abs(lateral - truth.lateral), abs(lateral - there)) < touch + self.min_gap:
                return True
        return False

    def __call__(self, truth, sensing, proposed: int):
        # Asked every motor step, so that the advisor's lane choice stays current.
        advised = self._advisor()(truth, sensing)
        if advised == proposed:
            return None
        if not (self.danger(truth, int(proposed)) or self.in_the_way(truth)):
            return None
        self.interventions += 1
        return advised

    def _advisor(self) -> ScriptedAdvisor:
        if self.advisor is None:
            raise attach_error("ScriptedCorrector", "corrector=ScriptedCorrector()")
        return self.advisor


class KeyboardCorrector:
    """A person steps in with the paper's keys in the PyBullet GUI (``render_mode="human"``).

    While a key is held down (up arrow fast, left arrow left, right arrow right, ``m``
    medium, ``s`` slow) its action runs in place of the proposed one; with no key held it
    offers nothing, and the learners drive. ``attach(world)`` (the env calls it) takes the
    world's GUI window (:class:`marl_attn.advisors.keyboard.Keyboard`).
    """

    name = "keyboard-corrector"

    def __init__(self):
        self.keyboard: Keyboard | None = None
        self.interventions = 0

    def attach(self, world) -> None:
        """Read keys from ``world``'s client, which must be a GUI connection."""
        self.keyboard = Keyboard.of_world(world, "KeyboardCorrector")

    def __call__(self, truth=None, sensing=None, proposed=None):
        """The action of the key held down now, or None."""
        if self.keyboard is None:
            raise attach_error("KeyboardCorrector", "corrector=KeyboardCorrector()")
        held = self.keyboard.read().held
        if held is not None:
            self.interventions += 1
        return held
