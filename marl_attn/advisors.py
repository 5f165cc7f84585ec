"""Advisors: drivers that choose motor actions from privileged information.

An advisor is any callable ``advisor(truth, sensing) -> motor action`` (0 fast, 1 left,
2 right, 3 medium, 4 slow) with an optional ``name``; the env calls ``attach(world)`` when it
builds its World and ``reset()`` at every reset, if the advisor has them.

- :class:`ScriptedAdvisor`, the default phase-1 driver: an expert on ground truth and the
  track's geometry that keeps right and overtakes on the left.
- :class:`KeyboardAdvisor`: a person at the PyBullet GUI with the paper's keys.
- :class:`marl_attn.demos.DemoAdvisor`: a recorded drive, replayed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from marl_attn.world.epuck import BODY_RADIUS, Pose, body_velocity, integrate
from marl_attn.world.track import Track

FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
TOUCH = 2 * BODY_RADIUS  # [m] centre distance of two touching E-pucks
_COLLISION_COST = 1e5
_OFF_ROAD_COST = 1e3


@dataclass(frozen=True)
class DrivingParams:
    """The scripted driver's settings (every field: unit, default).

    Steering: each control period the driver rolls each motor action out one period, then
    each motor action held for the rest of a ``horizon``-period plan, and runs the first action
    of the cheapest plan. A plan's cost sums, every period: (distance from the reference line
    / ``lateral_scale``)^2 + (heading error / ``heading_scale``)^2, a steep penalty where the
    body comes within ``road_margin`` of the road edge, a penalty for coming within
    ``follow_gap`` of a robot in its way and a far larger one for touching one, and
    ``speed_weight`` x 10 per fast-action period of progress missed (against a target speed).
    """

    horizon: int = 3  # [control periods] length of a plan (first action, then one held)
    lookahead: float = 0.10  # [m] down the road to the point the heading aims at
    lateral_scale: float = 0.01  # [m] offset from the reference line that costs 1 a period
    heading_scale: float = 0.35  # [rad] heading error that costs 1 a period
    speed_weight: float = 0.6  # [cost / fast-action period] weight of progress missed
    road_margin: float = 0.004  # [m] the body keeps this far inside the road edge
    change_slope: float = 0.35  # [m/m] the steepest lateral drift of the reference line
    lead: float = 0.03  # [m] the reference line leads the robot by this much
    pass_distance: float = 0.45  # [m] arc length ahead within which a robot is in the way
    enter_gap: float = 0.15  # [m] least arc-length gap to a robot in a lane moved into
    change_time: float = 2.0  # [s] a lane change, for the closing speeds of other robots
    follow_gap: float = 0.16  # [m] arc length kept to a robot ahead in the way
    plan_time: float = 10.0  # [s] over which the two lanes' progress is compared
    pass_gain: float = 0.20  # [m] of progress over plan_time the left lane must offer more
    keep_right: float = 0.05  # [m] of progress the right lane may offer less, to go back
    wait_time: float = 8.0  # [s] how far ahead a blocked driver looks for a gap

    def __post_init__(self):
        if self.horizon < 1:
            raise ValueError(f"ScriptedAdvisor: horizon must be at least 1, got {self.horizon}")
        if self.keep_right >= self.pass_gain:
            raise ValueError(
                f"ScriptedAdvisor: keep_right {self.keep_right} must be below pass_gain "
                f"{self.pass_gain}, or the driver would swap lanes back and forth"
            )


@dataclass(frozen=True)
class Other:
    """Another robot seen from the ego robot, in road coordinates."""

    ahead: float  # [m] arc length from the ego robot to it, + ahead
    lateral: float  # [m] its lateral offset, + left
    speed: float  # [m/s] along its lane
    lane: int  # 0 right, 1 left

    def after(self, t: float, ego_travel: float) -> Other:
        """Where it is after ``t`` seconds, when the ego robot has gone ``ego_travel`` metres."""
        return Other(self.ahead + self.speed * t - ego_travel, self.lateral, self.speed, self.lane)


class ScriptedAdvisor:
    """An expert driver on ground truth: keeps right (lane 0), overtakes on the left.

    **Lanes** (a rule the camera can read, which makes the demonstration learnable,
    reference/learner.md). It drives in lane 0, and moves to lane 1 only when another robot
    is in its way there and lane 1 offers ``pass_gain`` more progress over ``plan_time``
    (the nearest robot ahead in each lane, moving on at its speed, less ``follow_gap``); it
    returns to lane 0 as soon as lane 0 offers nearly as much (``keep_right``). A lane is
    moved into only with room: no robot there within ``enter_gap``, widened by the closing
    speed over ``change_time``; a robot ahead there too slow to follow (slower than the
    ``slow`` action) must leave room to pass and return. A driver that wants to change lanes
    but cannot picks the speed (fast, medium or slow) that opens a gap soonest, looking
    ``wait_time`` ahead; slow if none does.

    **Steering**: a short search over motor-action plans on exact kinematics, the other
    robots moving along their lanes (:class:`DrivingParams`); the reference line is the
    target lane's centre, reached from the present offset along a slope of at most
    ``change_slope``.

    ``ScriptedAdvisor(track, motor_actions, control_period, **params)``: ``motor_actions``
    are the five (left, right) wheel speeds [rad/s] in the order fast, left, right, medium,
    slow, ``control_period`` [s] how long each is held; ``params`` are the fields of
    :class:`DrivingParams`.
    """

    name = "scripted"

    def __init__(
        self,
        track: Track,
        motor_actions: list[tuple[float, float]],
        control_period: float,
        **params,
    ):
        known = {f.name for f in dataclasses.fields(DrivingParams)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise TypeError(
                f"ScriptedAdvisor: unknown parameter(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        self.params = DrivingParams(**params)
        self._bind(track, motor_actions, control_period)
        self.lane = 0
        self._lat0 = 0.0
        self._speed = self.vmax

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
                "ScriptedAdvisor: needs the 5 motor actions (fast, left, right, medium, slow), "
                f"got {len(motor_actions)}"
            )
        self.track = track
        self.actions = [(float(a), float(b)) for a, b in motor_actions]
        self.dt = float(control_period)
        self.speeds = [body_velocity(w)[0] for w in self.actions]
        self.vmax = max(max(self.speeds), 1e-6)
        self.vslow = min((v for v in self.speeds if v > 0), default=0.0)
        self.limit = track.half_width - BODY_RADIUS - self.params.road_margin

    # -- acting --------------------------------------------------------------------------
    def __call__(self, truth, sensing=None) -> int:
        reach = self.vmax * self.params.plan_time + TOUCH
        others = [o for o in self._others(truth) if abs(o.ahead) < reach]
        lane, self._speed = self._choose_lane(others)
        self._lat0 = truth.lateral
        return self._plan(truth, self.track.lane_offset(lane), others)

    def _others(self, truth) -> list[Other]:
        """The other robots relative to the ego robot."""
        length = self.track.length
        out = []
        for arc, lateral, speed in truth.obstacles:
            d = (arc - truth.arc_length + length / 2) % length - length / 2
            out.append(Other(d, lateral, speed, 0 if lateral < 0 else 1))
        return out

    # -- lanes ---------------------------------------------------------------------------
    def _choose_lane(self, others: list[Other]) -> tuple[int, float]:
        """(the lane to drive in, the target speed [m/s])."""
        prm = self.params
        here, there = self.lane, 1 - self.lane
        p_here, p_there = self._progress(others, here), self._progress(others, there)
        if here == 0:
            want = p_there > p_here + prm.pass_gain
        else:
            want = p_there >= p_here - prm.keep_right
        if not want:
            return here, self.vmax
        blocker = self._blocker(others, here)
        if self._can_enter(others, there, blocker):
            self.lane = there
            return there, self.vmax
        return here, self._wait_speed(others, there, blocker)

    def _progress(self, others: list[Other], lane: int) -> float:
        """[m] how far the robot could get in ``lane`` over ``plan_time``."""
        prm = self.params
        best = self.vmax * prm.plan_time
        for o in others:
            if o.lane == lane and o.ahead > -TOUCH:
                best = min(best, max(0.0, o.ahead + o.speed * prm.plan_time - prm.follow_gap))
        return best

    def _blocker(self, others: list[Other], lane: int) -> float:
        """[m] arc length to the nearest robot ahead in ``lane`` (inf if none)."""
        return min((o.ahead for o in others if o.lane == lane and o.ahead > -TOUCH), default=1e9)

    def _can_enter(self, others: list[Other], lane: int, passing: float) -> bool:
        """Whether ``lane`` has room to move into; ``passing`` [m]: how far ahead the robot
        to be overtaken is."""
        prm = self.params
        v_change = self.speeds[LEFT]
        for o in others:
            if o.lane != lane:
                continue
            if o.ahead < 0:  # behind: it must not catch up while we change lanes
                need = prm.enter_gap + max(0.0, o.speed - v_change) * prm.change_time
                ok = -o.ahead >= need
            elif o.speed > self.vslow:  # ahead and followable: room to slot in behind it
                need = prm.enter_gap + max(0.0, v_change - o.speed) * prm.change_time
                ok = o.ahead >= need
            else:  # ahead and too slow to follow: room to pass and return before it
                t_pass = (min(passing, prm.pass_distance) + prm.enter_gap + TOUCH) / self.vmax
                need = prm.enter_gap + (self.vmax - o.speed) * (t_pass + prm.change_time)
                ok = o.ahead >= need
            if not ok:
                return False
        return True

    def _wait_speed(self, others: list[Other], lane: int, blocker: float) -> float:
        """[m/s] the speed that lets the robot into ``lane`` soonest without closing within
        ``follow_gap`` of the robot ahead; the slowest if none does within ``wait_time``."""
        prm = self.params
        v_block = min((o.speed for o in others if o.ahead == blocker), default=0.0)
        best_t, best_v = math.inf, self.vslow
        for v in sorted({self.speeds[FAST], self.speeds[MEDIUM], self.speeds[SLOW]}):
            for k in range(int(prm.wait_time / self.dt) + 1):
                t = k * self.dt
                gap = blocker + (v_block - v) * t
                if gap < prm.follow_gap:
                    break
                if self._can_enter([o.after(t, v * t) for o in others], lane, gap):
                    if t < best_t or (t == best_t and v > best_v):
                        best_t, best_v = t, v
                    break
        return best_v

    # -- steering ------------------------------------------------------------------------
    def _plan(self, truth, target: float, others: list[Other]) -> int:
        """The first action of the cheapest plan towards lateral offset ``target``."""
        near = [o for o in others if abs(o.ahead) < 0.6]
        pose = Pose(truth.x, truth.y, truth.yaw)
        s0 = truth.arc_length
        best, best_cost = FAST, math.inf
        for a, wheels in enumerate(self.actions):
            p1 = integrate(pose, wheels, self.dt)
            c1, hint = self._step_cost(p1, 1, s0, target, near, None)
            rest = min(self._hold_cost(p1, b, hint, s0, target, near) for b in range(5))
            if c1 + rest < best_cost:
                best, best_cost = a, c1 + rest
        return best

    def _hold_cost(self, pose: Pose, b: int, hint: int, s0, target, others) -> float:
        """Cost of holding action ``b`` for periods 2 .. horizon from ``pose``."""
        total = 0.0
        for t in range(2, self.params.horizon + 1):
            pose = integrate(pose, self.actions[b], self.dt)
            c, hint = self._step_cost(pose, t, s0, target, others, hint)
            total += c
        return total

    def _step_cost(self, pose: Pose, t: int, s0, target, others, hint) -> tuple[float, int]:
        """Cost of being at ``pose`` after ``t`` control periods, and the projection hint."""
        prm = self.params
        tr = self.track
        pr = tr.project(pose.x, pose.y, hint=hint)
        progress = (pr.arc_length - s0 + tr.length / 2) % tr.length - tr.length / 2
        e = (pr.lateral - self._reference(target, progress)) / prm.lateral_scale
        aim = self._reference(target, progress + prm.lookahead)
        tx, ty, _ = tr.pose_at(pr.arc_length + prm.lookahead, aim)
        want = math.atan2(ty - pose.y, tx - pose.x)
        psi = ((pose.yaw - want + math.pi) % (2 * math.pi) - math.pi) / prm.heading_scale
        cost = e * e + psi * psi
        excess = abs(pr.lateral) - self.limit
        if excess > 0:
            cost += _OFF_ROAD_COST * (1.0 + 100.0 * (excess / 0.001) ** 2)
        missed = abs(self._speed * t * self.dt - progress) / (self.vmax * self.dt)
        cost += prm.speed_weight * 10.0 * missed
        cost += self._traffic_cost(progress, pr.lateral, t, others)
        return cost, pr.index

    def _reference(self, target: float, ahead: float) -> float:
        """[m] the lateral offset to be at ``ahead`` metres down the road: the target lane's
        centre, reached from the present offset along a slope of at most ``change_slope``."""
        prm = self.params
        reach = prm.change_slope * (max(ahead, 0.0) + prm.lead)
        return self._lat0 + min(max(target - self._lat0, -reach), reach)

    def _traffic_cost(self, progress: float, lat: float, t: int, others) -> float:
        """Cost of the other robots' places after ``t`` periods, the robot ``progress``
        metres down the road at lateral offset ``lat``."""
        prm = self.params
        cost = 0.0
        for o in others:
            ds = o.ahead + o.speed * self.dt * t - progress
            dl = o.lateral - lat
            dist = math.hypot(ds, dl)
            if dist < TOUCH + 0.006:
                cost += _COLLISION_COST * (1.0 + (TOUCH + 0.006 - dist) / 0.01)
            if abs(dl) < TOUCH + 0.01 and 0.0 < ds < prm.follow_gap:
                cost += 300.0 * ((prm.follow_gap - ds) / prm.follow_gap) ** 2
        return cost
