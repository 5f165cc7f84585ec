"""The scripted driver's plan search, compiled (numba): every plan's poses on exact
kinematics, their projection on the road, and every plan's cost, in two loops.

The same arithmetic, in the same order, as the numpy expressions of
:class:`marl_attn.advisors.scripted.ScriptedAdvisor`'s reference path (``_totals_numpy``), so
that both give the same costs bit for bit: a plan's cost over its periods is summed as numpy
sums a row (:func:`row_sum`), a minimum is the first one (numpy's ``argmin``), and the road's
direction at a centre-line sample is the track's own ``headings``. The one function not
compiled is the arc tangent of the heading error: numpy's ``arctan2`` may use a vectorised
implementation (it does on AVX-512 machines) whose last bit differs from the C library's, so
the caller computes it with numpy between :func:`poses` and :func:`totals`.

Compiled once per machine (``cache=True`` keeps the machine code beside this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# rows of the work array ``out`` of :func:`poses` (each row shaped (plans, periods))
YAW, PROGRESS, LAT, REF, AIM_DY, AIM_DX = range(6)
ROWS = 6
# columns of ``road`` (centre-line samples) and of ``steps`` (a plan's period)
PX, PY, TX, TY, HEADING = range(5)
TURN, TURNING, RADIUS, LINE = range(4)
# columns of ``others`` (robots near enough to cost)
AHEAD, LATERAL, SPEED, FOLLOW = range(4)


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
def poses(x0, y0, yaw0, s0, steps, road, step, length, offsets, offsets_m,
          target, lat0, slope, lead, lookahead, out, heading_end):  # fmt: skip
    """Every plan's poses, projected on the road, and the aim of its heading.

    ``steps`` (periods, plans, 4): each period's turn [rad], turning (1 or 0), turn radius
    [m] and straight-line travel [m]; ``road`` (samples, 5): the centre line's points,
    tangents and headings; ``offsets`` the sample offsets from the robot's sample that are
    searched, ``offsets_m`` [m] the same times the sample spacing. Writes ``out`` (6, plans,
    periods): yaw [rad], progress from ``s0`` [m], lateral offset [m], the reference line's
    offset there [m], and the (dy, dx) [m] from each pose to the point ``lookahead`` down the
    reference line; ``heading_end`` (plans,) the road's direction at each plan's last pose.
    """
    h, n = steps.shape[0], steps.shape[1]
    samples = road.shape[0]
    m = offsets.shape[0]
    i0 = int(s0 / step)
    base = i0 * step - s0
    near_x, near_y = np.empty(m), np.empty(m)  # the searched samples' points, in a row
    dist2 = np.empty(m)
    for q in range(m):
        i = (i0 + offsets[q]) % samples
        near_x[q] = road[i, PX]
        near_y[q] = road[i, PY]
    for p in range(n):
        px, py, pyaw = x0, y0, yaw0
        sin0, cos0 = math.sin(pyaw), math.cos(pyaw)
        for k in range(h):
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
            # the nearest of the searched centre-line samples (the first of equals; numpy's
            # argmin also takes the first NaN, but with finite samples a NaN distance means
            # a NaN pose, whose distances are all NaN: the first sample either way)
            for q in range(m):  # a loop the compiler vectorises
                dx = px - near_x[q]
                dy = py - near_y[q]
                d2 = dx * dx
                d2 += dy * dy
                dist2[q] = d2
            best, bj = np.inf, 0
            for q in range(m):
                if dist2[q] < best:
                    best, bj = dist2[q], q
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
            f = ((s0 + aim) % length) / step
            a = int(f) % samples
            b = (a + 1) % samples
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
    return (a + np.pi) % (2 * np.pi) - np.pi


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
def totals(out, aim, heading_end, others, speed, vmax_dt, dt, limit, turn_radius,
           lateral_scale, heading_scale, speed_weight10, touch_clear, follow_gap,
           cost, total, first):  # fmt: skip
    """Every plan's cost; returns the first action of the cheapest (the first of equals).

    ``out`` and ``heading_end`` from :func:`poses`; ``aim`` (plans, periods) [rad] the
    direction of each pose's aim point (numpy's ``arctan2`` of ``out``'s dy, dx);
    ``others`` (robots, 4): arc length ahead [m], lateral offset [m], speed [m/s] and 1 if
    it is followed (in the lane driven in), 0 if not. ``cost`` (plans, periods) and ``total``
    (plans,) are written: each period's cost, each plan's sum with its end's swing."""
    n, h = cost.shape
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
            for o in range(others.shape[0]):
                ds = others[o, AHEAD] + others[o, SPEED] * dt * t - progress
                dl = others[o, LATERAL] - lat
                near = touch_clear - math.hypot(ds, dl)
                tc = 1e5 * (1.0 + near / 0.01) if near > 0 else 0.0
                if others[o, FOLLOW] != 0.0:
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
