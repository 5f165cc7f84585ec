"""The learners' inner loops, compiled (numba): a mixture's densities, responsibilities and
update, the belief of eq. (9) and a diagonal Kalman step, each one loop over the components.

The arrays are small (a few hundred components of 4 to 32 numbers): as numpy expressions
each step was a dozen calls whose overhead outweighed their arithmetic (the profile in
docs/performance.md). The formulas are the ones the callers' docstrings state; sums run in
component order (the same order for every action, so actions with the same evidence keep
exactly the same belief). Compiled once per machine (``cache=True`` keeps the machine code
beside this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def log_density(x, mu, var, logdet, n, cst):
    """(squared Mahalanobis distances, log densities) of x to components 0 .. n-1:
    d2_j = sum_k (x_k - mu_jk)^2 / var_jk and -0.5 (d2_j + logdet_j + cst)."""
    dim = x.shape[0]
    d2 = np.empty(n)
    logd = np.empty(n)
    for j in range(n):
        s = 0.0
        for k in range(dim):
            t = x[k] - mu[j, k]
            s += t * t / var[j, k]
        d2[j] = s
        logd[j] = -0.5 * (s + logdet[j] + cst)
    return d2, logd


@njit(cache=True)
def responsibilities(logd, logsp):
    """h_j proportional to exp(logd_j + logsp_j), summing to 1 (the largest term is 1
    before the normalisation: no overflow, no all-zero sum)."""
    n = logd.shape[0]
    h = np.empty(n)
    top = -np.inf
    for j in range(n):
        v = logd[j] + logsp[j]
        h[j] = v
        if v > top:
            top = v
    total = 0.0
    for j in range(n):
        e = math.exp(h[j] - top)
        h[j] = e
        total += e
    for j in range(n):
        h[j] /= total
    return h


@njit(cache=True)
def update(x, h, mu, var, sp, logdet, age, n, floor, floor_all):
    """Every used component towards x by its responsibility h_j (in place): sp_j += h_j,
    w = h_j / sp_j, mu_j += w d, var_j = max((1 - w)(var_j + w d^2), floor), logdet_j =
    sum_k log var_jk. A component with h_j = 0 only ages (``floor_all``: its variances are
    floored too)."""
    dim = x.shape[0]
    for j in range(n):
        age[j] += 1.0
        hj = h[j]
        if hj == 0.0:
            if floor_all:
                s = 0.0
                for k in range(dim):
                    if var[j, k] < floor:
                        var[j, k] = floor
                    s += math.log(var[j, k])
                logdet[j] = s
            continue
        sp[j] += hj
        w = hj / sp[j]
        s = 0.0
        for k in range(dim):
            d = x[k] - mu[j, k]
            mu[j, k] += w * d
            v = (1.0 - w) * (var[j, k] + w * d * d)
            if v < floor:
                v = floor
            var[j, k] = v
            s += math.log(v)
        logdet[j] = s


@njit(cache=True)
def log_belief(W, n, logd, colsum, lprior):
    """The normalised log of P(a_i) sum_j exp(logd_j) W[j, i] / colsum_i over components
    0 .. n-1 (eq. 9; exp(logd_j - max logd): the largest term is W[j, i], no underflow)."""
    actions = W.shape[1]
    top = -np.inf
    for j in range(n):
        if logd[j] > top:
            top = logd[j]
    like = np.zeros(actions)
    for j in range(n):
        e = math.exp(logd[j] - top)
        for i in range(actions):
            like[i] += W[j, i] * e
    lb = np.empty(actions)
    best = -np.inf
    for i in range(actions):
        lb[i] = lprior[i] + math.log(like[i] / colsum[i])
        if lb[i] > best:
            best = lb[i]
    total = 0.0
    for i in range(actions):
        total += math.exp(lb[i] - best)
    norm = best + math.log(total)
    for i in range(actions):
        lb[i] -= norm
    return lb


@njit(cache=True)
def diagonal_td(w, P, phi, phi_next, gamma, q, r_var, z):
    """One Kalman step with a diagonal covariance P (in place) and the row h = phi - gamma
    phi_next (zero-padded to len(w)): predict P += q; y = z - h.w, S = h.(P h) + r_var,
    w += y P h / S, P = max(P - (P h)^2 / S, 1e-12). Returns (y, S)."""
    m = w.shape[0]
    h = np.zeros(m)
    for j in range(phi.shape[0]):
        h[j] = phi[j]
    for j in range(phi_next.shape[0]):
        h[j] -= gamma * phi_next[j]
    y = z
    s = r_var
    for j in range(m):
        P[j] += q
        y -= h[j] * w[j]
        s += h[j] * (P[j] * h[j])
    for j in range(m):
        ph = P[j] * h[j]
        k = ph / s
        w[j] += k * y
        p = P[j] - k * ph
        P[j] = p if p > 1e-12 else 1e-12
    return y, s


@njit(cache=True)
def shrink(W, h, against, eta, floor):
    """W[j, b] = max(W[j, b] (1 - g), floor) with g = clip(eta h_j against_b, 0, 1), for
    components 0 .. len(h)-1 (in place; each entry the same arithmetic as the numpy form)."""
    actions = W.shape[1]
    for j in range(h.shape[0]):
        eh = eta * h[j]
        for b in range(actions):
            g = eh * against[b]
            if g < 0.0:
                g = 0.0
            elif g > 1.0:
                g = 1.0
            v = W[j, b] * (1.0 - g)
            W[j, b] = v if v > floor else floor


@njit(cache=True)
def weaken(W, h, a, rate, floor):
    """A failure of action a (in place): W[j, a] = max(W[j, a] (1 - g_j), floor) and
    g_j / (A - 1) added to every other action's W[j, b], g_j = rate h_j."""
    actions = W.shape[1]
    for j in range(h.shape[0]):
        g = rate * h[j]
        v = W[j, a] * (1.0 - g)
        W[j, a] = v if v > floor else floor
        if actions > 1:
            spread = g / (actions - 1)
            for b in range(actions):
                if b != a:
                    W[j, b] += spread
