"""Statistics of evaluations and sweeps: the Wilson interval of a failure rate, and the
interquartile mean (IQM) over seeds with a stratified-bootstrap interval (rliable,
Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

- :func:`wilson`: the 95% Wilson score interval of ``k`` failures in ``n`` episodes, a pair
  of rates in [0, 1]; sound for small ``n`` and for ``k`` 0 or ``n``, where the normal
  approximation collapses to a point.
- :func:`iqm`: the mean of the middle half of the values (25% trimmed from each end, as
  ``rliable.metrics.aggregate_iqm``).
- :func:`iqm_interval`: the IQM over seeds and its 95% percentile interval from rliable's
  stratified bootstrap (one task: the seeds are resampled with replacement). Needs the
  ``sweep`` extra (``pip install 'marl-attn[sweep]'``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile
INSTALL_HINT = "pip install 'marl-attn[sweep]'"
BOOTSTRAP_REPS = 2000  # resamples of the bootstrap (rliable's default is 50000; 2000 agree
# with it to about 0.005 of the spread of 10 seeds and take a fraction of the time)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (lower, upper) of a rate of ``k`` successes in ``n`` trials
    (``z``: the normal quantile; the default gives 95%). ``n`` 0: the whole range (0, 1)."""
    if not 0 <= k <= n:
        raise ValueError(f"wilson: need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # k == 0 or n: the bound is exactly the end of the range (rounding may leave 1e-17)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def failure_rate(k: int, n: int) -> dict:
    """``{"failures": k, "episodes": n, "rate": k / n, "ci95": [lower, upper]}``."""
    lo, hi = wilson(k, n)
    return {"failures": int(k), "episodes": int(n), "rate": k / n if n else float("nan"),
            "ci95": [lo, hi]}  # fmt: skip


def iqm(values) -> float:
    """The interquartile mean: the mean of the values left when a quarter (rounded down, as
    ``scipy.stats.trim_mean``) is cut from each end of the sorted list."""
    from scipy.stats import trim_mean

    vals = np.asarray([v for v in values if v is not None], dtype=float)
    if not len(vals):
        raise ValueError("iqm: no values")
    return float(trim_mean(vals, proportiontocut=0.25, axis=None))


class RliableMissing(ValueError):
    """rliable is not installed, or does not import (it is the ``sweep`` extra)."""


def require_rliable():
    """rliable's ``library`` and ``metrics`` modules, or :class:`RliableMissing` (one line
    saying how to install them)."""
    try:
        from rliable import library, metrics
    except ImportError as e:
        raise RliableMissing(
            f"rliable does not import ({e}); install it with {INSTALL_HINT}"
        ) from None
    return library, metrics


def iqm_interval(values, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict | None:
    """The IQM of ``values`` (one a seed; None ignored) and its 95% stratified-bootstrap
    interval from rliable: ``{"iqm", "ci95": [lower, upper], "n"}``; None without values.
    ``seed`` fixes the bootstrap's resamples (the same values give the same interval)."""
    vals = np.asarray([v for v in values if v is not None], dtype=float)
    if not len(vals):
        return None
    if np.ptp(vals) == 0.0:  # every seed the same: so is every resample
        return {"iqm": float(vals[0]), "ci95": [float(vals[0])] * 2, "n": len(vals)}
    library, metrics = require_rliable()
    scores = {"x": vals.reshape(-1, 1)}  # (runs, tasks): the seeds of one task

    def aggregate(x):
        return np.array([metrics.aggregate_iqm(x)])

    with warnings.catch_warnings():  # arch's notice that RandomState is deprecated
        warnings.simplefilter("ignore", FutureWarning)
        point, interval = library.get_interval_estimates(
            scores, aggregate, reps=reps, random_state=np.random.RandomState(seed)
        )
    lo, hi = (float(v) for v in np.asarray(interval["x"]).reshape(2))
    return {"iqm": float(point["x"][0]), "ci95": [lo, hi], "n": len(vals)}
