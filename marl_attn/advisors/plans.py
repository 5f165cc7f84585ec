"""The scripted driver compiled (numba): its lane choice (:mod:`~.lanes`), every plan's poses
on exact kinematics, their projection on the road, and every plan's cost.

The same arithmetic, in the same order, as the Python and numpy reference path of
:class:`marl_attn.advisors.scripted.ScriptedAdvisor` (``compiled = False``), so that both
give the same costs bit for bit: a plan's cost over its periods is summed as numpy sums a
row (:func:`row_sum`), a minimum is the first one (numpy's ``argmin``), and the road's
direction at a centre-line sample is the track's own ``headings``. The one function not
compiled is the arc tangent of the heading error: numpy's ``arctan2`` may use a vectorised
implementation (it does on AVX-512 machines) whose last bit differs from the C library's, so
:class:`Compiled` computes it with numpy between :func:`drive` and :func:`totals`.

Compiled once per machine (``cache=True`` keeps the machine code beside this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from marl_attn.advisors import lanes
from marl_attn.advisors.lanes import py_mod

# rows of the work array ``out`` of :func:`poses` (each row shaped (plans, periods))
YAW, PROGRESS, LAT, REF, AIM_DY, AIM_DX = range(6)
ROWS = 6
# columns of ``road`` (centre-line samples) and of ``steps`` (a plan's period)
PX, PY, TX, TY, HEADING = range(5)
TURN, TURNING, RADIUS, LINE = range(4)
# columns of ``near`` (the robots near enough to cost)
AHEAD, LATERAL, SPEED, FOLLOW = range(4)
# the entries of ``prm`` (floats)
(
    STEP, LENGTH, SLOPE, LEAD, LOOKAHEAD, HALF_WIDTH, LANE_WIDTH, VMAX_DT, DT, LIMIT,
    TURN_RADIUS, LATERAL_SCALE, HEADING_SCALE, SPEED_WEIGHT10, TOUCH_CLEAR, FOLLOW_GAP, N_PRM,
) = range(17)  # fmt: skip


class Compiled:
    """The compiled driver of one :class:`~marl_attn.advisors.scripted.ScriptedAdvisor`: its
    numbers laid out for the loops, and the work arrays (``total``: each plan's cost at the
    last call)."""

    def __init__(self, adv, touch: float, traffic_range: float, stride: int):
        prm, tr = adv.params, adv.track
        n, h = adv._v.shape
        self.first = adv._first
        self.steps = np.ascontiguousarray(
            np.stack([np.stack([t, f.astype(float), r, ln], axis=1) for t, f, r, ln in adv._steps])
        )
        # a plan's poses up to period k are those of the first plan with the same steps
        st = self.steps
        self.share = np.array(
            [[next(q for q in range(p + 1) if np.array_equal(st[: k + 1, q], st[: k + 1, p]))
              for p in range(n)] for k in range(h)], dtype=np.intp,
        )  # fmt: skip
        self.road = np.ascontiguousarray(np.column_stack([tr.points, tr.tangents, tr.headings]))
        self.offsets = np.arange(-adv._behind, adv._ahead + 1, stride)
        self.offsets_m = self.offsets * tr.step
        values = {
            STEP: tr.step, LENGTH: tr.length, SLOPE: prm.change_slope, LEAD: prm.lead,
            LOOKAHEAD: prm.lookahead, HALF_WIDTH: tr.half_width, LANE_WIDTH: tr.spec.lane_width,
            VMAX_DT: adv.vmax * adv.dt, DT: adv.dt, LIMIT: adv.limit,
            TURN_RADIUS: adv.turn_radius, LATERAL_SCALE: prm.lateral_scale,
            HEADING_SCALE: prm.heading_scale, SPEED_WEIGHT10: prm.speed_weight * 10.0,
            TOUCH_CLEAR: touch + prm.clearance, FOLLOW_GAP: prm.follow_gap,
        }  # fmt: skip
        self.prm = np.array([values[i] for i in range(N_PRM)])
        values = {
            lanes.PLAN_TIME: prm.plan_time, lanes.PASS_DISTANCE: prm.pass_distance,
            lanes.PASS_GAIN: prm.pass_gain, lanes.KEEP_RIGHT: prm.keep_right,
            lanes.FOLLOW_GAP: prm.follow_gap, lanes.FOLLOW_TIME: prm.follow_time,
            lanes.ENTER_GAP: prm.enter_gap, lanes.SLOT_GAP: prm.slot_gap,
            lanes.CHANGE_TIME: prm.change_time, lanes.WAIT_TIME: prm.wait_time,
            # adv.speeds: fast, left, right, medium, slow; a lane change runs at left's
            lanes.VMAX: adv.vmax, lanes.VSLOW: adv.vslow, lanes.V_CHANGE: adv.speeds[1],
            lanes.V_FAST: adv.speeds[0], lanes.V_MEDIUM: adv.speeds[3],
            lanes.V_SLOW: adv.speeds[4], lanes.DT: adv.dt, lanes.TOUCH: touch,
            lanes.TRAFFIC_RANGE: traffic_range,
        }  # fmt: skip
        self.lane_prm = np.array([values[i] for i in range(lanes.N_PRM)])
        self.out = np.empty((ROWS, n, h))
        self.heading_end = np.empty(n)
        self.cost = np.empty((n, h))
        self.total = np.empty(n)
        self.others = self.near = np.empty((0, 4))

    def __call__(self, truth, lane: int) -> tuple[int, int, float]:
        """(motor action, lane, target speed [m/s]) in ``truth``'s state, driving in
        ``lane`` until now."""
        obstacles = truth.obstacles
        obstacles = np.array(obstacles, dtype=float) if obstacles else np.empty((0, 3))
        if len(obstacles) > len(self.others):
            self.others, self.near = np.empty((len(obstacles), 4)), np.empty((len(obstacles), 4))
        out = self.out
        lane, speed, near = drive(
            obstacles, float(truth.x), float(truth.y), float(truth.yaw), float(truth.arc_length),
            float(truth.lateral), lane, self.lane_prm, self.prm, self.steps, self.share,
            self.road, self.offsets, self.offsets_m, self.others, self.near, out,
            self.heading_end,
        )  # fmt: skip
        aim = np.arctan2(out[AIM_DY], out[AIM_DX])  # numpy's: see the module's docstring
        action = totals(out, aim, self.heading_end, self.near, near, speed, self.prm,
                        self.cost, self.total, self.first)  # fmt: skip
        return int(action), lane, speed


@njit(cache=True)
def drive(obstacles, x0, y0, yaw0, s0, lat0, lane, lane_prm, prm, steps, share, road,
          offsets, offsets_m, others, near, out, heading_end):  # fmt: skip
    """The lane and target speed (:func:`marl_attn.advisors.lanes.decide`), then every
    plan's poses towards that lane's centre (:func:`poses`): (lane, speed [m/s], robots
    near)."""
    lane, speed, k = lanes.decide(obstacles, s0, prm[LENGTH], lane, lane_prm, others, near)
    target = -prm[HALF_WIDTH] + (lane + 0.5) * prm[LANE_WIDTH]  # Track.lane_offset
    poses(x0, y0, yaw0, s0, target, lat0, prm, steps, share, road, offsets, offsets_m, out,
          heading_end)  # fmt: skip
    return lane, speed, k


@njit(cache=True)
def _clip(x, lo, hi):
    """numpy's ``clip`` of a number: the larger of x and lo, then the smaller of it and hi
    (NaN passes)."""
    if not math.isnan(x):
        x = x if x > lo else lo
    if not math.isnan(x):
        x = x if x < hi else hi
    return x


@njit(cache=True)
def _reference(ahead, target, lat0, slope, lead):
    """[m] the reference line's lateral offset ``ahead`` metres down the road."""
    a = ahead
    if not (a >= 0.0 or math.isnan(a)):  # numpy's maximum(ahead, 0.0)
        a = 0.0
    reach = slope * (a + lead)
    return lat0 + _clip(target - lat0, -reach, reach)


@njit(cache=True)
def _nearest(px, py, near_x, near_y, dist2, bits):
    """The index of the first of the points (near_x, near_y) nearest to (px, py): numpy's
    argmin of (px - near_x)^2 + (py - near_y)^2, computed in that order into ``dist2``.

    Branch-free loops the compiler vectorises: a squared distance is never negative (nor
    -0.0), and non-negative doubles order as their bit patterns do as integers, so the least
    is an integer minimum over ``bits`` (``dist2`` viewed as int64), then the first index
    holding it. (px, py) must not be NaN."""
    m = near_x.shape[0]
    for q in range(m):
        dx = px - near_x[q]
        dy = py - near_y[q]
        d2 = dx * dx
        d2 += dy * dy
        dist2[q] = d2
    low = bits[0]
    for q in range(m):
        b = bits[q]
        low = b if b < low else low
    j = m
    for q in range(m):
        c = q if bits[q] == low else m
        j = c if c < j else j
    return j


@njit(cache=True)
def poses(x0, y0, yaw0, s0, target, lat0, prm, steps, share, road, offsets, offsets_m, out,
          heading_end):  # fmt: skip
    """Every plan's poses from (``x0``, ``y0``, ``yaw0``) at arc length ``s0``, projected
    on the road, and the aim of their heading, for the reference line from lateral offset
    ``lat0`` to ``target`` [m].

    ``steps`` (periods, plans, 4): each period's turn [rad], turning (1 or 0), turn radius
    [m] and straight-line travel [m]; ``share`` (periods, plans): the first plan with the
    same steps up to that period (its poses are copied, not computed again); ``road``
    (samples, 5): the centre line's points, tangents and headings; ``offsets`` the sample
    offsets from the robot's sample that are searched, ``offsets_m`` [m] the same times the
    sample spacing. Writes ``out`` (6, plans, periods): yaw [rad], progress from ``s0`` [m],
    lateral offset [m], the reference line's offset there [m], and the (dy, dx) [m] from
    each pose to the point ``lookahead`` down the reference line; ``heading_end`` (plans,)
    the road's direction at each plan's last pose.
    """
    h, n = steps.shape[0], steps.shape[1]
    step, length = prm[STEP], prm[LENGTH]
    slope, lead, lookahead = prm[SLOPE], prm[LEAD], prm[LOOKAHEAD]
    samples = road.shape[0]
    m = offsets.shape[0]
    i0 = int(s0 / step)
    base = i0 * step - s0
    near_x, near_y = np.empty(m), np.empty(m)  # the searched samples' points, in a row
    dist2 = np.empty(m)
    bits = dist2.view(np.int64)
    for q in range(m):
        i = (i0 + offsets[q]) % samples
        near_x[q] = road[i, PX]
        near_y[q] = road[i, PY]
    kept = np.empty((4, n, h))  # x, y, sin and cos of the yaw after each period
    s_yaw0, c_yaw0 = math.sin(yaw0), math.cos(yaw0)
    for p in range(n):
        px, py, pyaw = x0, y0, yaw0
        sin0, cos0 = s_yaw0, c_yaw0
        for k in range(h):
            same = share[k, p]
            if same != p:  # the same steps so far as an earlier plan: the same poses
                px, py, pyaw = kept[0, same, k], kept[1, same, k], out[YAW, same, k]
                sin0, cos0 = kept[2, same, k], kept[3, same, k]
                for row in range(ROWS):
                    out[row, p, k] = out[row, same, k]
                kept[0, p, k], kept[1, p, k], kept[2, p, k], kept[3, p, k] = px, py, sin0, cos0
                if k == h - 1:
                    heading_end[p] = heading_end[same]
                continue
            yaw1 = pyaw + steps[k, p, TURN]
            sin1, cos1 = math.sin(yaw1), math.cos(yaw1)
            r = steps[k, p, RADIUS]
            line = steps[k, p, LINE]
            if steps[k, p, TURNING] != 0.0:
                px = px + r * (sin1 - sin0)
                py = py + -r * (cos1 - cos0)
            else:
                px = px + line * cos0
                py = py + line * sin0
            pyaw, sin0, cos0 = yaw1, sin1, cos1
            kept[0, p, k], kept[1, p, k], kept[2, p, k], kept[3, p, k] = px, py, sin0, cos0
            # the nearest of the searched centre-line samples: the first of equals (numpy's
            # argmin also takes the first NaN: with finite samples a NaN distance means a
            # NaN pose, whose distances are all NaN, so the first sample)
            bj = 0
            if not (math.isnan(px) or math.isnan(py)):
                bj = _nearest(px, py, near_x, near_y, dist2, bits)
            i = (i0 + offsets[bj]) % samples
            d0, d1 = px - road[i, PX], py - road[i, PY]
            t0, t1 = road[i, TX], road[i, TY]
            along = d0 * t0 + d1 * t1
            lat = -d0 * t1 + d1 * t0
            progress = (base + offsets_m[bj]) + along
            out[YAW, p, k] = pyaw
            out[PROGRESS, p, k] = progress
            out[LAT, p, k] = lat
            out[REF, p, k] = _reference(progress, target, lat0, slope, lead)
            if k == h - 1:
                heading_end[p] = road[i, HEADING]
            # the point the heading aims at, on the reference line
            aim = progress + lookahead
            ref = _reference(aim, target, lat0, slope, lead)
            f = py_mod(s0 + aim, length) / step
            a = int(f)
            if a >= samples:  # f >= 0: a % samples
                a %= samples
            b = a + 1 if a + 1 < samples else 0
            w = f - np.floor(f)
            ax = (1 - w) * road[a, PX] + w * road[b, PX]
            ay = (1 - w) * road[a, PY] + w * road[b, PY]
            tx = (1 - w) * road[a, TX] + w * road[b, TX]
            ty = (1 - w) * road[a, TY] + w * road[b, TY]
            norm = math.hypot(tx, ty)
            tx /= norm
            ty /= norm
            out[AIM_DY, p, k] = (ay + tx * ref) - py
            out[AIM_DX, p, k] = (ax - ty * ref) - px


@njit(cache=True)
def _wrap(a):
    """An angle wrapped into [-pi, pi) (the numpy path's ``_wrap``)."""
    return py_mod(a + np.pi, 2 * np.pi) - np.pi


@njit(cache=True)
def _off_road(lat, limit):
    """The numpy path's ``_off_road`` of one lateral offset [m]."""
    excess = abs(lat) - limit
    if not (excess >= 0.0 or math.isnan(excess)):  # numpy's maximum(excess, 0.0)
        excess = 0.0
    if excess > 0:
        return 1e3 * (1.0 + 1e8 * excess * excess)
    return 0.0


@njit(cache=True)
def row_sum(a, lo, hi):
    """a[lo:hi] summed as numpy sums a row: pairwise, eight partial sums in blocks of up
    to 128 numbers, one running sum below eight."""
    n = hi - lo
    if n < 8:
        res = 0.0
        for i in range(lo, hi):
            res += a[i]
        return res
    if n <= 128:
        r = a[lo : lo + 8].copy()
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                r[j] += a[lo + i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    half = n // 2
    half -= half % 8
    return row_sum(a, lo, lo + half) + row_sum(a, lo + half, hi)


@njit(cache=True)
def totals(out, aim, heading_end, near, n_near, speed, prm, cost, total, first):
    """Every plan's cost; returns the first action of the cheapest (the first of equals).

    ``out`` and ``heading_end`` from :func:`poses`; ``aim`` (plans, periods) [rad] the
    direction of each pose's aim point (numpy's ``arctan2`` of ``out``'s dy, dx);
    the first ``n_near`` rows of ``near`` (robots, 4): arc length ahead [m], lateral offset [m],
    speed [m/s] and 1 if it is followed (in the lane driven in), 0 if not; ``speed`` [m/s]
    the target speed. ``cost`` (plans, periods) and ``total``
    (plans,) are written: each period's cost, each plan's sum with its end's swing."""
    n, h = cost.shape
    vmax_dt, dt, limit, turn_radius = prm[VMAX_DT], prm[DT], prm[LIMIT], prm[TURN_RADIUS]
    lateral_scale, heading_scale = prm[LATERAL_SCALE], prm[HEADING_SCALE]
    speed_weight10, touch_clear = prm[SPEED_WEIGHT10], prm[TOUCH_CLEAR]
    follow_gap = prm[FOLLOW_GAP]
    for p in range(n):
        for k in range(h):
            t = k + 1.0
            lat = out[LAT, p, k]
            progress = out[PROGRESS, p, k]
            psi = _wrap(out[YAW, p, k] - aim[p, k]) / heading_scale
            e = (lat - out[REF, p, k]) / lateral_scale
            c = e * e + psi * psi
            c += _off_road(lat, limit)
            missed = abs(speed * t * dt - progress) / vmax_dt
            c += speed_weight10 * missed
            for o in range(n_near):
                ds = near[o, AHEAD] + near[o, SPEED] * dt * t - progress
                dl = near[o, LATERAL] - lat
                # hypot(ds, dl) >= max(|ds|, |dl|) (it is within an ulp of the true length,
                # which is not below that float): no collision cost without computing it
                tc = 0.0
                if abs(ds) < touch_clear and abs(dl) < touch_clear:
                    gap = touch_clear - math.hypot(ds, dl)
                    tc = 1e5 * (1.0 + gap / 0.01) if gap > 0 else 0.0
                if near[o, FOLLOW] != 0.0:
                    behind = abs(dl) < touch_clear and ds > 0.0 and ds < follow_gap
                    if behind:
                        q = (follow_gap - ds) / follow_gap
                        tc = tc + 300.0 * (q * q)
                    else:
                        tc = tc + 0.0
                c += tc
            cost[p, k] = c
    best, arg = np.inf, 0
    row = cost.reshape(-1)
    for p in range(n):
        rel = _wrap(out[YAW, p, h - 1] - heading_end[p])
        sign = 1.0 if rel > 0 else (-1.0 if rel < 0 else (0.0 if rel == 0 else rel))  # np.sign
        swing = out[LAT, p, h - 1] + sign * turn_radius * (1.0 - math.cos(rel))
        v = row_sum(row, p * h, p * h + h) + _off_road(swing, limit)
        total[p] = v
        if v < best or (math.isnan(v) and not math.isnan(best)):
            best, arg = v, p
            if math.isnan(v):
                break
    return first[arg]
