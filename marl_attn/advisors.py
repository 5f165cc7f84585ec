"""Advisors: drivers that choose motor actions from privileged information.

An advisor is any callable ``advisor(truth, sensing) -> motor action`` (0 fast, 1 left,
2 right, 3 medium, 4 slow) with an optional ``name``; the env calls ``attach(world)`` when it
builds its World and ``reset()`` at every reset, if the advisor has them.

- :class:`ScriptedAdvisor`, the default phase-1 driver: an expert on ground truth and the
  track's geometry that keeps right and overtakes on the left.
- :class:`KeyboardAdvisor`: a person at the PyBullet GUI with the paper's keys.
- ``marl_attn.demos.DemoAdvisor``: a recorded drive, replayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marl_attn.world.epuck import BODY_RADIUS, Pose, body_velocity, integrate
from marl_attn.world.track import Track

FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
TOUCH = 2 * BODY_RADIUS  # [m] centre distance of two touching E-pucks


@dataclass(frozen=True)
class Other:
    """Another robot seen from the ego robot, in road coordinates."""

    ahead: float  # [m] arc length from the ego robot to it, in (-L/2, L/2]
    lateral: float  # [m] its lateral offset, + left
    speed: float  # [m/s] along its lane
    lane: int  # 0 right, 1 left


class ScriptedAdvisor:
    """An expert driver on ground truth: keeps right (lane 0), overtakes on the left.

    **Lanes** (a rule the camera can read, which makes the demonstration learnable,
    reference/learner.md). It drives in lane 0. When another robot in lane 0 is within
    ``pass_distance`` ahead it moves to lane 1 if lane 1 can be entered (no robot there within
    ``enter_gap``, widened by the closing speed over ``change_time``; a robot ahead in lane 1
    that is slower than the ``slow`` action must also leave room to pass and return). In lane
    1 it returns right once lane 0 is free from ``return_gap`` behind to ``pass_distance``
    ahead and can be entered.

    **Steering** (pure pursuit by search). Each control period it rolls every motor action
    out one period, followed by each motor action held for the rest of a ``horizon``-period
    plan (exact kinematics; other robots moving along their lanes), and runs the first action
    of the cheapest plan. A plan's cost sums, at every step: the squared distance from the
    target lane's centre (``lateral_scale``), the squared heading error against the bearing of
    the lane's centre ``lookahead`` ahead (``heading_scale``), a steep penalty where the body
    would leave the road (within ``road_margin`` of the edge), a penalty for coming within
    ``follow_gap`` (along the road) of a robot in its way and a much larger one for touching
    it, less a reward for progress along the road (``speed_weight``).
    """

    name = "scripted"

    def __init__(
        self,
        track: Track,
        motor_actions: list[tuple[float, float]],
        control_period: float,
        *,
        horizon: int = 3,
        lookahead: float = 0.10,
        lateral_scale: float = 0.01,
        heading_scale: float = 0.35,
        speed_weight: float = 0.6,
        road_margin: float = 0.004,
        pass_distance: float = 0.45,
        return_gap: float = 0.15,
        enter_gap: float = 0.15,
        change_time: float = 2.0,
        follow_gap: float = 0.16,
        change_slope: float = 0.35,
        lead: float = 0.03,
    ):
        """``track``: the road; ``motor_actions``: the five (left, right) wheel speeds [rad/s]
        in the order fast, left, right, medium, slow; ``control_period`` [s] of one action.

        Parameters (units, defaults):

        - ``horizon`` [control periods], 3: length of a plan (first action, then one held).
        - ``lookahead`` [m], 0.10: how far ahead on the lane centre the heading aims.
        - ``lateral_scale`` [m], 0.01: distance from the lane centre that costs as much as
          ``heading_scale`` of heading error.
        - ``heading_scale`` [rad], 0.35: heading error that costs 1 a step.
        - ``speed_weight`` [cost per fast-action period of progress], 0.6: the reward for
          progress along the road.
        - ``road_margin`` [m], 0.004: the body keeps at least this far inside the road edge.
        - ``pass_distance`` [m], 0.45: a robot in lane 0 this close ahead is overtaken.
        - ``return_gap`` [m], 0.15: the robot overtaken must be this far behind to return.
        - ``enter_gap`` [m], 0.15: the least arc-length gap to robots in a lane entered.
        - ``change_time`` [s], 2.0: how long a lane change takes, for closing speeds.
        - ``follow_gap`` [m], 0.16: keep this gap (arc length, centre to centre) to a robot
          ahead in the way.
        """
        if horizon < 1:
            raise ValueError(f"ScriptedAdvisor: horizon must be at least 1, got {horizon}")
        self.horizon = int(horizon)
        self.lookahead = lookahead
        self.lateral_scale = lateral_scale
        self.heading_scale = heading_scale
        self.speed_weight = speed_weight
        self.road_margin = road_margin
        self.pass_distance = pass_distance
        self.return_gap = return_gap
        self.enter_gap = enter_gap
        self.change_time = change_time
        self.follow_gap = follow_gap
        self.change_slope = change_slope
        self.lead = lead
        self._lat0 = 0.0
        self._gain = speed_weight
        self._bind(track, motor_actions, control_period)
        self.lane = 0

    @classmethod
    def for_world(cls, world, **params) -> ScriptedAdvisor:
        """The advisor for a :class:`marl_attn.world.world.World` (its track, actions, period)."""
        return cls(world.track, world.actions, world.dt, **params)

    def attach(self, world) -> None:
        """Drive ``world``: adopt its track, motor actions and control period."""
        self._bind(world.track, world.actions, world.dt)

    def reset(self) -> None:
        """A new episode: back to the right lane."""
        self.lane = 0

    def _bind(self, track: Track, motor_actions, control_period: float) -> None:
        if len(motor_actions) != 5:
            raise ValueError(
                f"ScriptedAdvisor: needs the 5 motor actions (fast, left, right, medium, slow), "
                f"got {len(motor_actions)}"
            )
        self.track = track
        self.actions = [(float(a), float(b)) for a, b in motor_actions]
        self.dt = float(control_period)
        self.speeds = [body_velocity(w)[0] for w in self.actions]
        self.vmax = max(abs(v) for v in self.speeds) or 1.0
        self.vslow = min(v for v in self.speeds if v > 0) if max(self.speeds) > 0 else 0.0
        self.limit = track.half_width - BODY_RADIUS - road_margin_default(self)

    # -- traffic -------------------------------------------------------------------------
    def _others(self, truth) -> list[Other]:
        """The other robots relative to the ego robot (nearest first along the road)."""
        length = self.track.length
        out = []
        for arc, lateral, speed in truth.obstacles:
            d = (arc - truth.arc_length + length / 2) % length - length / 2
            out.append(Other(d, lateral, speed, 0 if lateral < 0 else 1))
        return sorted(out, key=lambda o: abs(o.ahead))

    def _lane_blocked(self, others: list[Other], lane: int) -> bool:
        """A robot in ``lane`` from ``return_gap`` behind to ``pass_distance`` ahead."""
        return any(
            o.lane == lane and -self.return_gap <= o.ahead <= self.pass_distance for o in others
        )

    def _can_enter(self, others: list[Other], lane: int, passing: float) -> bool:
        """Whether ``lane`` has room to move into; ``passing`` [m]: how far ahead the robot
        being overtaken is (0 when returning)."""
        v_change = self.speeds[LEFT]
        v_pass = self.vmax
        for o in others:
            if o.lane != lane:
                continue
            if o.ahead < 0:  # behind: it must not catch up while we change lanes
                need = self.enter_gap + max(0.0, o.speed - v_change) * self.change_time
                if -o.ahead < need:
                    return False
            elif o.speed > self.vslow:  # ahead and followable: room to slot in behind it
                need = self.enter_gap + max(0.0, v_change - o.speed) * self.change_time
                if o.ahead < need:
                    return False
            else:  # ahead and too slow to follow: room to pass and return before it
                t_pass = (passing + self.return_gap + TOUCH) / max(v_pass - 0.0, 1e-6)
                need = self.enter_gap + (v_pass - o.speed) * (t_pass + self.change_time)
                if o.ahead < need:
                    return False
        return True

    def _choose_lane(self, others: list[Other]) -> tuple[int, bool]:
        """(the lane to drive in, whether to wait: blocked and unable to pass)."""
        if self.lane == 0:
            ahead = [o.ahead for o in others if o.lane == 0 and 0 <= o.ahead <= self.pass_distance]
            if ahead:
                if not self._can_enter(others, 1, min(ahead)):
                    return 0, True
                self.lane = 1
        elif not self._lane_blocked(others, 0) and self._can_enter(others, 0, 0.0):
            self.lane = 0
        return self.lane, False

    # -- planning ------------------------------------------------------------------------
    def __call__(self, truth, sensing=None) -> int:
        others = [o for o in self._others(truth) if abs(o.ahead) < 1.0]
        lane, wait = self._choose_lane(others)
        self._gain = -self.speed_weight if wait else self.speed_weight
        target = self.track.lane_offset(lane)
        self._lat0 = truth.lateral
        pose = Pose(truth.x, truth.y, truth.yaw)
        hint = None
        best, best_cost = FAST, math.inf
        for a, wheels in enumerate(self.actions):
            p1 = integrate(pose, wheels, self.dt)
            c1, hint1 = self._step_cost(p1, 1, truth.arc_length, target, others, hint)
            hint = hint1 if hint is None else hint
            rest = min(
                (self._hold_cost(p1, b, hint1, truth.arc_length, target, others) for b in range(5)),
                default=0.0,
            )
            if c1 + rest < best_cost:
                best, best_cost = a, c1 + rest
        return best

    def _hold_cost(self, pose, b, hint, s0, target, others) -> float:
        """Cost of holding action ``b`` for steps 2 .. horizon from ``pose``."""
        total = 0.0
        for t in range(2, self.horizon + 1):
            pose = integrate(pose, self.actions[b], self.dt)
            c, hint = self._step_cost(pose, t, s0, target, others, hint)
            total += c
        return total

    def _step_cost(self, pose, t, s0, target, others, hint) -> tuple[float, int]:
        """Cost of being at ``pose`` after ``t`` control periods, and the projection hint."""
        tr = self.track
        pr = tr.project(pose.x, pose.y, hint=hint)
        progress = (pr.arc_length - s0 + tr.length / 2) % tr.length - tr.length / 2
        e = (pr.lateral - self._reference(target, progress)) / self.lateral_scale
        ahead = progress + self.lookahead
        tx, ty, _ = tr.pose_at(pr.arc_length + self.lookahead, self._reference(target, ahead))
        want = math.atan2(ty - pose.y, tx - pose.x)
        psi = ((pose.yaw - want + math.pi) % (2 * math.pi) - math.pi) / self.heading_scale
        cost = e * e + psi * psi
        excess = abs(pr.lateral) - self.limit
        if excess > 0:
            cost += 1e3 + (excess / 0.001) ** 2 * 100.0
        cost -= self._gain * 10.0 * progress / (self.vmax * self.dt)
        cost += self._traffic_cost(pr.arc_length, pr.lateral, t, others, s0)
        return cost, pr.index

    def _reference(self, target: float, ahead: float) -> float:
        """[m] the lateral offset to be at ``ahead`` metres down the road: the target lane's
        centre, reached from the present offset along a slope of at most ``change_slope``."""
        reach = self.change_slope * (max(ahead, 0.0) + self.lead)
        return self._lat0 + min(max(target - self._lat0, -reach), reach)

    def _traffic_cost(self, s, lat, t, others, s0) -> float:
        """Cost of the other robots' predicted places after ``t`` periods near (s, lat)."""
        cost = 0.0
        length = self.track.length
        ego_ahead = (s - s0 + length / 2) % length - length / 2
        for o in others:
            ds = o.ahead + o.speed * self.dt * t - ego_ahead
            dl = o.lateral - lat
            dist = math.hypot(ds, dl)
            if dist < TOUCH + 0.006:
                cost += 1e5 * (1.0 + (TOUCH + 0.006 - dist) / 0.01)
            if abs(dl) < TOUCH + 0.01 and 0.0 < ds < self.follow_gap:
                cost += 300.0 * ((self.follow_gap - ds) / self.follow_gap) ** 2
        return cost


def road_margin_default(advisor: ScriptedAdvisor) -> float:
    return advisor.road_margin
