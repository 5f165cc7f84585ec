"""The scripted driver's choice of lane and target speed, compiled (numba).

The same decisions, in the same arithmetic, as the Python methods of
:class:`marl_attn.advisors.scripted.ScriptedAdvisor` (``_others``, ``_choose_lane`` and the
methods it calls), which stay as the reference: Python's ``min`` and ``max`` of two numbers
keep the first of equals, and so do the ternaries here. :func:`decide` also lists the robots
near enough for the plan costs (:func:`marl_attn.advisors.plans.totals`).

Compiled once per machine (``cache=True`` keeps the machine code beside this file).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# the entries of ``prm`` (floats; lengths [m], times [s], speeds [m/s])
(
    PLAN_TIME, PASS_DISTANCE, PASS_GAIN, KEEP_RIGHT, FOLLOW_GAP, FOLLOW_TIME, ENTER_GAP,
    SLOT_GAP, CHANGE_TIME, WAIT_TIME, VMAX, VSLOW, V_CHANGE, V_FAST, V_MEDIUM, V_SLOW, DT,
    TOUCH, TRAFFIC_RANGE, N_PRM,
) = range(20)  # fmt: skip
# columns of ``others`` (the robots within reach, relative to the ego robot)
AHEAD, LATERAL, SPEED, LANE = range(4)


@njit(cache=True)
def py_mod(x, m):
    """Python's (and numpy's) ``x % m`` for m > 0, without the division where x is within
    one period of [0, m): there the result is x, x - m or x + m, each exact or rounded as
    ``%`` rounds it."""
    if 0.0 <= x < m:
        return x
    if m <= x < 2.0 * m:
        return x - m  # exact (Sterbenz), as fmod's result is
    return x % m


@njit(cache=True)
def _min(a, b):
    """Python's ``min(a, b)``: b only if it is smaller."""
    return b if b < a else a


@njit(cache=True)
def _max(a, b):
    """Python's ``max(a, b)``: b only if it is larger."""
    return b if b > a else a


@njit(cache=True)
def _progress(others, n, lane, prm):
    best = prm[VMAX] * prm[PLAN_TIME]
    for i in range(n):
        if others[i, LANE] == lane and others[i, AHEAD] > -prm[TOUCH]:
            reach = others[i, AHEAD] + others[i, SPEED] * prm[PLAN_TIME] - prm[FOLLOW_GAP]
            best = _min(best, _max(0.0, reach))
    return best


@njit(cache=True)
def _blocker(others, n, lane, prm):
    found, best = False, 1e9
    for i in range(n):
        if others[i, LANE] == lane and others[i, AHEAD] > -prm[TOUCH]:
            best = _min(best, others[i, AHEAD]) if found else others[i, AHEAD]
            found = True
    return best


@njit(cache=True)
def _follow_speed(others, n, lane, prm):
    v = prm[VMAX]
    for i in range(n):
        if others[i, LANE] == lane and others[i, AHEAD] > 0:
            gap = others[i, AHEAD] - prm[FOLLOW_GAP]
            v = _min(v, others[i, SPEED] + gap / prm[FOLLOW_TIME])
    return _min(_max(v, prm[VSLOW]), prm[VMAX])


@njit(cache=True)
def _can_enter(others, n, lane, passing, moved, t, ego_travel, prm):
    """Whether ``lane`` has room; ``moved``: with the robots moved on ``t`` [s] and the ego
    robot ``ego_travel`` [m] (``Other.after``)."""
    for i in range(n):
        if others[i, LANE] != lane:
            continue
        speed = others[i, SPEED]
        ahead = others[i, AHEAD]
        if moved:
            ahead = ahead + speed * t - ego_travel
        if ahead < 0:
            need = prm[ENTER_GAP] + _max(0.0, speed - prm[V_CHANGE]) * prm[CHANGE_TIME]
            ok = -ahead >= need
        elif speed > prm[VSLOW]:
            ok = ahead >= prm[SLOT_GAP]
        else:
            t_pass = (_min(passing, prm[PASS_DISTANCE]) + prm[ENTER_GAP] + prm[TOUCH]) / prm[VMAX]
            need = prm[ENTER_GAP] + (prm[VMAX] - speed) * (t_pass + prm[CHANGE_TIME])
            ok = ahead >= need
        if not ok:
            return False
    return True


@njit(cache=True)
def _wait_speed(others, n, lane, blocker, prm):
    found, v_block = False, 0.0
    for i in range(n):
        if others[i, AHEAD] == blocker:
            v_block = _min(v_block, others[i, SPEED]) if found else others[i, SPEED]
            found = True
    # sorted({fast, medium, slow}): each value once (the first of equals), ascending
    vs = np.empty(3)
    k = 0
    for v in (prm[V_FAST], prm[V_MEDIUM], prm[V_SLOW]):
        new = True
        for j in range(k):
            if vs[j] == v:
                new = False
        if new:
            j = k
            while j > 0 and vs[j - 1] > v:
                vs[j] = vs[j - 1]
                j -= 1
            vs[j] = v
            k += 1
    best_t, best_v = np.inf, prm[VSLOW]
    dt = prm[DT]
    for iv in range(k):
        v = vs[iv]
        for step in range(int(prm[WAIT_TIME] / dt) + 1):
            t = step * dt
            gap = blocker + (v_block - v) * t
            if gap < prm[FOLLOW_GAP]:
                break
            if _can_enter(others, n, lane, gap, True, t, v * t, prm):
                if t < best_t or (t == best_t and v > best_v):
                    best_t, best_v = t, v
                break
    return best_v


@njit(cache=True)
def decide(obstacles, s_ego, length, lane, prm, others, near):
    """(lane, target speed [m/s], robots near) for the ego robot at arc length ``s_ego`` [m]
    in ``lane`` (0 right, 1 left) of a road ``length`` [m] long.

    ``obstacles`` (robots, 3): arc length [m], lateral offset [m], speed [m/s] of the other
    robots; ``others`` (robots, 4) is written with those within reach (ahead [m], lateral,
    speed, lane), ``near`` (robots, 4) with those within ``prm[TRAFFIC_RANGE]`` of arc length
    for the plan costs (ahead, lateral, speed, 1 if in the lane chosen, else 0)."""
    reach = prm[VMAX] * prm[PLAN_TIME] + prm[TOUCH]
    n = 0
    half = length / 2
    for i in range(obstacles.shape[0]):
        lateral = obstacles[i, 1]
        d = py_mod(obstacles[i, 0] - s_ego + half, length) - half
        if abs(d) < reach:
            others[n, AHEAD] = d
            others[n, LATERAL] = lateral
            others[n, SPEED] = obstacles[i, 2]
            others[n, LANE] = 0.0 if lateral < 0 else 1.0
            n += 1
    here, there = lane, 1 - lane
    p_here, p_there = _progress(others, n, here, prm), _progress(others, n, there, prm)
    if here == 0:
        in_way = _blocker(others, n, 0, prm) <= prm[PASS_DISTANCE]
        want = in_way and p_there > p_here + prm[PASS_GAIN]
    else:
        want = p_there >= p_here - prm[KEEP_RIGHT]
    if not want:
        chosen, speed = here, _follow_speed(others, n, here, prm)
    else:
        blocker = _blocker(others, n, here, prm)
        if _can_enter(others, n, there, blocker, False, 0.0, 0.0, prm):
            chosen, speed = there, _follow_speed(others, n, there, prm)
        else:
            chosen, speed = here, _wait_speed(others, n, there, blocker, prm)
    k = 0
    for i in range(n):
        if abs(others[i, AHEAD]) < prm[TRAFFIC_RANGE]:
            near[k, 0] = others[i, AHEAD]
            near[k, 1] = others[i, LATERAL]
            near[k, 2] = others[i, SPEED]
            near[k, 3] = 1.0 if others[i, LANE] == chosen else 0.0
            k += 1
    return chosen, speed, k
