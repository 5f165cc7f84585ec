"""Advisors: drivers that choose motor actions from privileged information.

An advisor is any callable ``advisor(truth, sensing) -> motor action`` (0 fast, 1 left,
2 right, 3 medium, 4 slow) with an optional ``name``; the env calls ``attach(world)`` when it
builds its World and ``reset()`` at every reset, if the advisor has them.

- :class:`ScriptedAdvisor`, the default phase-1 driver: an expert on ground truth and the
  track's geometry that keeps right and overtakes on the left.
- :class:`KeyboardAdvisor`: a person at the PyBullet GUI with the paper's keys (in
  :mod:`marl_attn.advisors.keyboard`, with the held-key API the keyboard corrector shares).
- :class:`marl_attn.advisors.demos.DemoAdvisor`: a recorded drive, replayed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from marl_attn.advisors import plans as _kernels
from marl_attn.world.epuck import BODY_RADIUS, body_velocity
from marl_attn.world.track import Track

FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
TOUCH = 2 * BODY_RADIUS  # [m] centre distance of two touching E-pucks
_COLLISION_COST = 1e5
_OFF_ROAD_COST = 1e3
_STRIDE = 4  # centre-line samples between those a plan's poses are projected on
_TRAFFIC_RANGE = 0.6  # [m] arc length within which another robot adds to a plan's cost


@dataclass(frozen=True)
class DrivingParams:
    """The scripted driver's settings (every field: unit, default).

    Steering: each control period the driver rolls each motor action out one period, then
    each motor action held for the rest of a ``horizon``-period plan, and runs the first action
    of the cheapest plan. A plan's cost sums, every period: (distance from the reference line
    / ``lateral_scale``)^2 + (heading error against the point ``lookahead`` down the reference
    line / ``heading_scale``)^2; a steep penalty where the body comes within ``road_margin``
    of the road edge; a penalty for closing within ``follow_gap`` behind a robot in the lane
    it drives in, and a far larger one for coming within ``clearance`` of any robot; and
    ``speed_weight`` x 10 per fast-action period of progress off the target speed. At the
    plan's end, the road penalty also applies where the robot would swing to if it turned
    back at once on its tightest turn (so that it never heads off the road too steeply to
    recover).
    """

    horizon: int = 4  # [control periods] length of a plan (first action, then one held)
    lookahead: float = 0.10  # [m] down the road to the point the heading aims at
    lateral_scale: float = 0.01  # [m] offset from the reference line that costs 1 a period
    heading_scale: float = 0.35  # [rad] heading error that costs 1 a period
    speed_weight: float = 0.6  # [cost / fast-action period] weight of progress missed
    road_margin: float = 0.004  # [m] the body keeps this far inside the road edge
    change_slope: float = 0.35  # [m/m] the steepest lateral drift of the reference line
    lead: float = 0.03  # [m] the reference line leads the robot by this much
    pass_distance: float = 0.45  # [m] arc length ahead within which a robot is in the way
    enter_gap: float = 0.15  # [m] least arc-length gap to a robot in a lane moved into
    slot_gap: float = 0.25  # [m] least arc-length gap to a robot ahead to follow, to move in
    change_time: float = 2.0  # [s] a lane change, for the closing speeds of other robots
    follow_gap: float = 0.16  # [m] arc length kept to a robot ahead in the way
    follow_time: float = 2.0  # [s] over which a follower closes to follow_gap
    clearance: float = 0.01  # [m] least gap between the bodies of two robots in a plan
    plan_time: float = 30.0  # [s] over which the two lanes' progress is compared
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


class Other(NamedTuple):
    """Another robot seen from the ego robot, in road coordinates (a tuple: made a few times
    every control period, at a third of a frozen dataclass's cost)."""

    ahead: float  # [m] arc length from the ego robot to it, + ahead
    lateral: float  # [m] its lateral offset, + left
    speed: float  # [m/s] along its lane
    lane: int  # 0 right, 1 left

    def after(self, t: float, ego_travel: float) -> Other:
        """Where it is after ``t`` seconds, when the ego robot has gone ``ego_travel`` metres."""
        return Other(self.ahead + self.speed * t - ego_travel, self.lateral, self.speed, self.lane)


class ScriptedAdvisor:
    """An expert driver on ground truth: keeps right (lane 0), overtakes on the left.

    **Lanes** (a rule the camera can read, which makes the demonstration learnable: an advisor
    that passes on either side is not). It drives in lane 0 and moves to lane 1 only when a
    robot is in its way there (within ``pass_distance``) and lane 1 offers ``pass_gain`` more
    progress over ``plan_time`` (the nearest robot ahead in each lane moving on at its speed,
    less ``follow_gap``); it returns to lane 0 as soon as lane 0 offers nearly as much
    (``keep_right``). It moves into a lane only with room: a robot behind there at least
    ``enter_gap`` back, more if it closes in during a ``change_time`` lane change; a robot ahead
    there at least ``slot_gap`` ahead if it can be followed (faster than the slow action), else
    far enough to pass and return before it. A driver that wants to change lanes but cannot
    picks the speed (fast, medium or slow) that opens a gap soonest, looking ``wait_time``
    ahead, without closing within ``follow_gap`` of the robot ahead (slow if none does).
    Otherwise its target speed is the fast action's, less when a robot ahead in its lane is
    within reach (closing to ``follow_gap`` over ``follow_time``).

    **Steering**: a short search over motor-action plans on exact kinematics, the other
    robots moving along their lanes (:class:`DrivingParams`); the reference line is the
    target lane's centre, reached from the present offset along a slope of at most
    ``change_slope``.

    **Speed**: both run compiled (numba, :mod:`marl_attn.advisors.lanes` and
    :mod:`marl_attn.advisors.plans`), some 0.02 to 0.03 ms a call against 0.2 to 0.3 ms for
    the Python and numpy reference path (``compiled = False``), which makes the same choices
    from the same numbers, bit for bit (``docs/performance-growth.md``).

    ``ScriptedAdvisor(track, motor_actions, control_period, **params)``: ``track`` the road
    (:class:`marl_attn.world.track.Track`), ``motor_actions`` the five (left, right) wheel
    speeds [rad/s] in the order fast, left, right, medium, slow, ``control_period`` [s] how
    long each is held; ``params`` are fields of :class:`DrivingParams`.
    """

    name = "scripted"
    #: True: the lane choice and the plan search run compiled (:mod:`~.lanes`,
    #: :mod:`~.plans`); False: the Python and numpy reference path. Both make the same
    #: choices from the same numbers, bit for bit.
    compiled = True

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
        radii = [abs(v / w) for v, w in map(body_velocity, self.actions) if abs(w) > 1e-9]
        self.turn_radius = min(radii, default=0.0)
        self._plans()

    def _plans(self) -> None:
        """Every plan's speed and turn rate per period: action a, then b held."""
        h = self.params.horizon
        pairs = [(a, b) for a in range(5) for b in range(5 if h > 1 else 1)]
        body = [body_velocity(w) for w in self.actions]
        self._first = np.array([a for a, _ in pairs])
        self._v = np.array([[body[a][0]] + [body[b][0]] * (h - 1) for a, b in pairs])
        self._w = np.array([[body[a][1]] + [body[b][1]] * (h - 1) for a, b in pairs])
        self._periods = np.arange(1, h + 1, dtype=float)
        # what each period of a rollout needs that does not depend on the start pose
        self._steps = []
        for k in range(h):
            v, w = self._v[:, k], self._w[:, k]
            turning = np.abs(w) > 1e-9
            r = np.where(turning, v / np.where(turning, w, 1.0), 0.0)
            self._steps.append((w * self.dt, turning, r, v * self.dt))
        reach = self.vmax * self.dt * h
        self._behind = int(0.1 / self.track.step)
        self._ahead = int((reach + 0.2) / self.track.step)
        self._compiled = _kernels.Compiled(self, TOUCH, _TRAFFIC_RANGE, _STRIDE)

    # -- acting --------------------------------------------------------------------------
    def __call__(self, truth, sensing=None) -> int:
        if not self.compiled:  # the reference: Python lanes, numpy plans
            reach = self.vmax * self.params.plan_time + TOUCH
            others = [o for o in self._others(truth) if abs(o.ahead) < reach]
            lane, self._speed = self._choose_lane(others)
            self._lat0 = truth.lateral
            return self._plan(truth, self.track.lane_offset(lane), others)
        action, self.lane, self._speed = self._compiled(truth, self.lane)
        self._lat0 = truth.lateral
        return action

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
            in_way = self._blocker(others, 0) <= prm.pass_distance
            want = in_way and p_there > p_here + prm.pass_gain
        else:
            want = p_there >= p_here - prm.keep_right
        if not want:
            return here, self._follow_speed(others, here)
        blocker = self._blocker(others, here)
        if self._can_enter(others, there, blocker):
            self.lane = there
            return there, self._follow_speed(others, there)
        return here, self._wait_speed(others, there, blocker)

    def _follow_speed(self, others: list[Other], lane: int) -> float:
        """[m/s] the speed that closes to ``follow_gap`` behind the nearest robot ahead in
        ``lane`` over ``follow_time`` (the fast action's if none is near)."""
        prm = self.params
        v = self.vmax
        for o in others:
            if o.lane == lane and o.ahead > 0:
                v = min(v, o.speed + (o.ahead - prm.follow_gap) / prm.follow_time)
        return min(max(v, self.vslow), self.vmax)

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
                ok = o.ahead >= prm.slot_gap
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
        """The first action of the cheapest plan towards lateral offset ``target`` [m].

        All plans at once: action a for one period, then action b for the rest of the
        horizon; poses (plans, periods) by exact kinematics, projected on the road nearby.
        """
        return int(self._first[np.argmin(self._totals_numpy(truth, target, others))])

    def _totals_numpy(self, truth, target: float, others: list[Other]) -> np.ndarray:
        """Every plan's cost (plans,), in numpy: the reference for the compiled path."""
        prm = self.params
        x, y, yaw = self._rollouts(truth.x, truth.y, truth.yaw)
        progress, lat, road = self._project(x, y, truth.arc_length)
        t = self._periods
        ref = self._reference(target, progress)
        aim_ahead = progress + prm.lookahead
        tx, ty = self._road_points(truth.arc_length + aim_ahead, self._reference(target, aim_ahead))
        psi = _wrap(yaw - np.arctan2(ty - y, tx - x)) / prm.heading_scale
        e = (lat - ref) / prm.lateral_scale
        cost = e * e + psi * psi
        cost += self._off_road(lat)
        missed = np.abs(self._speed * t * self.dt - progress) / (self.vmax * self.dt)
        cost += prm.speed_weight * 10.0 * missed
        for o in others:
            if abs(o.ahead) < _TRAFFIC_RANGE:
                cost += self._traffic_cost(o, progress, lat, t, follow=o.lane == self.lane)
        return cost.sum(axis=1) + self._off_road(self._swing(lat[:, -1], yaw[:, -1] - road[:, -1]))

    def _off_road(self, lat: np.ndarray) -> np.ndarray:
        """Cost of the body's centre at lateral offsets ``lat``: 0 within ``limit``, then a
        step and a steep rise (1e3 at the limit, 1e5 a millimetre beyond)."""
        excess = np.maximum(np.abs(lat) - self.limit, 0.0)
        return np.where(excess > 0, _OFF_ROAD_COST * (1.0 + 1e8 * excess * excess), 0.0)

    def _swing(self, lat: np.ndarray, heading: np.ndarray) -> np.ndarray:
        """[m] the farthest lateral offset of a robot at ``lat`` heading ``heading`` [rad]
        from the road's direction that turns back at once on the tightest turn."""
        rel = _wrap(heading)
        return lat + np.sign(rel) * self.turn_radius * (1.0 - np.cos(rel))

    def _rollouts(self, x0: float, y0: float, yaw0: float):
        """(x, y, yaw) [m, m, rad] of every plan after each period, shaped (plans, periods)."""
        n, h = self._v.shape
        x = np.empty((n, h))
        y = np.empty((n, h))
        yaw = np.empty((n, h))
        px, py, pyaw = np.full(n, x0), np.full(n, y0), np.full(n, yaw0)
        sin0, cos0 = np.sin(pyaw), np.cos(pyaw)
        for k, (turn, turning, r, line) in enumerate(self._steps):
            yaw1 = pyaw + turn
            sin1, cos1 = np.sin(yaw1), np.cos(yaw1)
            px = px + np.where(turning, r * (sin1 - sin0), line * cos0)
            py = py + np.where(turning, -r * (cos1 - cos0), line * sin0)
            pyaw, sin0, cos0 = yaw1, sin1, cos1
            x[:, k], y[:, k], yaw[:, k] = px, py, pyaw
        return x, y, yaw

    def _project(self, x: np.ndarray, y: np.ndarray, s0: float):
        """(progress along the road from ``s0`` [m], lateral offset [m], the road's direction
        [rad]) at points near ``s0``."""
        tr = self.track
        n = len(tr.s)
        i0 = int(s0 / tr.step)
        offsets = np.arange(-self._behind, self._ahead + 1, _STRIDE)
        idx = (i0 + offsets) % n
        pts, tans = tr.points[idx], tr.tangents[idx]
        rel = (i0 * tr.step - s0) + offsets * tr.step
        px, py = x.reshape(-1), y.reshape(-1)
        # squared distances of every pose to every point: dx * dx + dy * dy is the same sum
        # of two squares as ((xy - pts) ** 2).sum(axis=2), bit for bit, at a seventh the time
        dx = px[:, None] - pts[:, 0]
        dy = py[:, None] - pts[:, 1]
        d2 = dx * dx
        d2 += dy * dy
        j = np.argmin(d2, axis=1)
        d0, d1 = px - pts[j, 0], py - pts[j, 1]
        tj = tans[j]
        along = d0 * tj[:, 0] + d1 * tj[:, 1]
        lat = -d0 * tj[:, 1] + d1 * tj[:, 0]
        heading = np.arctan2(tj[:, 1], tj[:, 0])
        shape = x.shape
        return (rel[j] + along).reshape(shape), lat.reshape(shape), heading.reshape(shape)

    def _road_points(self, s: np.ndarray, lateral: np.ndarray):
        """(x, y) [m] of the road points at arc lengths ``s`` and lateral offsets ``lateral``."""
        tr = self.track
        n = len(tr.s)
        f = (s % tr.length) / tr.step
        i = f.astype(np.intp) % n
        w = (f - np.floor(f))[..., None]
        j = (i + 1) % n
        at = (1 - w) * tr.points[i] + w * tr.points[j]
        tan = (1 - w) * tr.tangents[i] + w * tr.tangents[j]
        tan /= np.hypot(tan[..., 0], tan[..., 1])[..., None]
        return at[..., 0] - tan[..., 1] * lateral, at[..., 1] + tan[..., 0] * lateral

    def _reference(self, target: float, ahead):
        """[m] the lateral offset to be at ``ahead`` metres down the road: the target lane's
        centre, reached from the present offset along a slope of at most ``change_slope``."""
        prm = self.params
        reach = prm.change_slope * (np.maximum(ahead, 0.0) + prm.lead)
        return self._lat0 + np.clip(target - self._lat0, -reach, reach)

    def _traffic_cost(self, o: Other, progress, lat, t, follow: bool) -> np.ndarray:
        """Cost of robot ``o`` after ``t`` periods to plans at (``progress``, ``lat``);
        ``follow``: it is in the lane driven in, keep ``follow_gap`` behind it."""
        prm = self.params
        ds = o.ahead + o.speed * self.dt * t - progress
        dl = o.lateral - lat
        near = TOUCH + prm.clearance - np.hypot(ds, dl)
        cost = np.where(near > 0, _COLLISION_COST * (1.0 + near / 0.01), 0.0)
        if not follow:
            return cost
        behind = (np.abs(dl) < TOUCH + prm.clearance) & (ds > 0.0) & (ds < prm.follow_gap)
        return cost + np.where(behind, 300.0 * ((prm.follow_gap - ds) / prm.follow_gap) ** 2, 0.0)


def _wrap(a):
    """Angles wrapped into [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi
