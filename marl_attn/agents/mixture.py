"""An incremental Gaussian mixture with diagonal covariances (after Heinen & Engel's IGMN).

Components live in preallocated arrays of ``k_max`` slots; slots ``0 .. n-1`` are in use.
All per-component work is one compiled loop over the used slots
(:mod:`marl_attn.agents.kernels`).

- Novelty: a point whose smallest squared Mahalanobis distance exceeds the chi-square
  quantile ``chi2(dim).ppf(1 - beta)`` starts a new component (mean = the point, variances
  ``sigma0**2``), while there is room; at the cap the nearest components absorb it.
- Update (exact weighted form): with h_j the responsibility and w_j = h_j / sp_j after
  sp_j += h_j, d = x - mu_j: mu_j += w_j d and var_j = (1 - w_j)(var_j + w_j d**2), floored at
  ``var_floor``. This keeps every variance positive for any w_j in [0, 1]. A component with
  h_j = 0 is left as it is (only its age grows), which is what the formulas give it; most
  responsibilities are exactly 0 far from a component, so only the others are computed.
- Pruning (optional): components older than ``prune_age`` updates with a soft mass below
  ``prune_mass`` are dropped, never below ``prune_keep`` components; the caller is told which
  slots moved so that parallel arrays (association, critic) stay aligned.

``log(sp)`` (the responsibilities' weights) and the last input's distances, log densities
and responsibilities are kept between changes of the mixture (a learner acts at an input and
then learns there, and asks for the next input's responsibilities when it learns and again
when it acts there): change its arrays only through these methods.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2

from marl_attn.agents import kernels

LOG_2PI = math.log(2.0 * math.pi)


class Mixture:
    """Diagonal Gaussian mixture over [0, 1]^dim with a fixed capacity."""

    def __init__(
        self,
        dim: int,
        k_max: int = 64,
        sigma0: float = 0.05,
        beta: float = 0.05,
        var_floor: float = 1e-5,
    ):
        if dim < 1 or k_max < 1 or sigma0 <= 0 or not 0 < beta < 1 or var_floor <= 0:
            raise ValueError(
                f"Mixture needs dim >= 1, k_max >= 1, sigma0 > 0, 0 < beta < 1, var_floor > 0; "
                f"got dim={dim}, k_max={k_max}, sigma0={sigma0}, beta={beta}, "
                f"var_floor={var_floor}"
            )
        self.dim, self.k_max = dim, k_max
        self.sigma0, self.beta, self.var_floor = sigma0, beta, var_floor
        self.threshold = float(chi2(dim).ppf(1.0 - beta))
        self.mu = np.zeros((k_max, dim))
        self.var = np.full((k_max, dim), sigma0**2)
        self.sp = np.zeros(k_max)  # soft mass (sum of responsibilities)
        self.logdet = np.full(k_max, dim * math.log(sigma0**2))  # sum_d log var, kept current
        self.age = np.zeros(k_max)  # updates since creation
        self.n = 0
        self.created = 0  # components ever created
        self.pruned = 0
        self._low_var = sigma0**2 < var_floor  # some used variance may lie below the floor
        self._changed()

    def _changed(self) -> None:
        """Forget what was kept (see the module docstring): after every change."""
        self._logsp: np.ndarray | None = None  # log(max(sp, 1e-12)) of the used slots, or None
        self._memo: tuple | None = None  # (input bytes, squared distances, log densities)
        self._memo_h: np.ndarray | None = None  # the responsibilities of the kept input

    # -- densities -----------------------------------------------------------------------
    def mahalanobis2(self, x: np.ndarray) -> np.ndarray:
        """(n,) squared Mahalanobis distances of x to the used components."""
        return self._densities(x)[0]

    def _densities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if x.shape != (self.dim,):  # the compiled loop reads dim numbers of x, unchecked
            raise ValueError(f"a mixture over {self.dim} numbers got an input of shape {x.shape}")
        return kernels.log_density(x, self.mu, self.var, self.logdet, self.n, self.dim * LOG_2PI)

    def _kept(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(squared distances, log densities) of x, computed once between changes (read-only)."""
        key = x.tobytes()
        memo = self._memo
        if memo is None or memo[0] != key:
            d2, logd = self._densities(x)
            d2.flags.writeable = logd.flags.writeable = False
            memo = self._memo = (key, d2, logd)
            self._memo_h = None
        return memo[1], memo[2]

    def log_density(self, x: np.ndarray, d2: np.ndarray | None = None) -> np.ndarray:
        """(n,) log N(x; mu_j, diag var_j) of the used components (``d2``: x's squared
        distances, if known; read-only when kept)."""
        if d2 is None:
            return self._kept(x)[1]
        memo = self._memo
        if memo is not None and d2 is memo[1]:
            return memo[2]
        return self._log_density_of(d2)

    def _log_density_of(self, d2: np.ndarray) -> np.ndarray:
        return -0.5 * (d2 + self.logdet[: self.n] + self.dim * LOG_2PI)

    def responsibilities(self, x: np.ndarray, logd: np.ndarray | None = None) -> np.ndarray:
        """(n,) P(M_j | x), proportional to N(x; M_j) * sp_j (log-sum-exp, never raw exp);
        ``logd``: x's log densities, if known. Read-only when kept."""
        if logd is None:
            logd = self.log_density(x)
        kept = self._memo is not None and logd is self._memo[2]
        if kept and self._memo_h is not None:
            return self._memo_h
        logsp = self._logsp
        if logsp is None:
            logsp = self._logsp = np.log(np.maximum(self.sp[: self.n], 1e-12))
        h = kernels.responsibilities(logd, logsp)
        if kept:
            h.flags.writeable = False
            self._memo_h = h
        return h

    # -- learning ------------------------------------------------------------------------
    def maybe_add(self, x: np.ndarray) -> tuple[bool, np.ndarray]:
        """Add a component at x if x is novel and there is room; returns (added, d2)."""
        d2 = self._kept(x)[0]
        if self.n == 0 or (self.n < self.k_max and d2.min() > self.threshold):
            self.add(x)
            return True, np.append(d2, 0.0)
        return False, d2

    def add(self, x: np.ndarray, sigma: float | None = None) -> bool:
        """Start a component at x (caller checks there is room); returns True."""
        assert self.n < self.k_max, "Mixture.add beyond k_max"
        j = self.n
        self.mu[j] = x
        self.var[j] = (self.sigma0 if sigma is None else sigma) ** 2
        self._low_var |= self.var[j, 0] < self.var_floor
        self.logdet[j] = np.log(self.var[j]).sum()
        self.sp[j] = 1.0
        self.age[j] = 0.0
        self.n += 1
        self._changed()
        self.created += 1
        return True

    def update(self, x: np.ndarray, h: np.ndarray) -> None:
        """Move every used component towards x by its responsibility (exact weighted form)."""
        if x.shape != (self.dim,) or h.shape != (self.n,):  # the loop reads them unchecked
            raise ValueError(
                f"update needs x of shape ({self.dim},) and h of shape ({self.n},), got "
                f"{x.shape} and {h.shape}"
            )
        floor_all, self._low_var = self._low_var, False
        kernels.update(x, h, self.mu, self.var, self.sp, self.logdet, self.age, self.n,
                       self.var_floor, floor_all)  # fmt: skip
        self._changed()

    def prune(self, age: float, mass: float, keep: int) -> np.ndarray | None:
        """Drop old light components (never below ``keep``); returns the new order of the old
        slots (``order[i]`` = old slot now at i) or None if nothing was dropped."""
        n = self.n
        drop = (self.age[:n] > age) & (self.sp[:n] < mass)
        if not drop.any() or n - int(drop.sum()) < keep:
            excess = n - keep
            if excess <= 0 or not drop.any():
                return None
            # Drop only the lightest of the candidates, down to ``keep`` components.
            cand = np.flatnonzero(drop)
            cand = cand[np.argsort(self.sp[cand])][:excess]
            drop = np.zeros(n, dtype=bool)
            drop[cand] = True
        order = np.r_[np.flatnonzero(~drop), np.flatnonzero(drop)]
        for arr in (self.mu, self.var, self.sp, self.age, self.logdet):
            arr[:n] = arr[order]
        self.n = int((~drop).sum())
        self.pruned += int(drop.sum())
        self._changed()
        return order

    # -- persistence ---------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        return {
            "mu": self.mu,
            "var": self.var,
            "sp": self.sp,
            "age": self.age,
            "counts": np.array([self.n, self.created, self.pruned]),
        }

    def set_state(self, st: dict[str, np.ndarray]) -> None:
        self.mu[:] = st["mu"]
        self.var[:] = st["var"]
        self.sp[:] = st["sp"]
        self.age[:] = st["age"]
        self.n, self.created, self.pruned = (int(v) for v in st["counts"])
        self._changed()
        self.logdet[:] = np.log(self.var).sum(axis=1)
        self._low_var = bool((self.var[: self.n] < self.var_floor).any())
