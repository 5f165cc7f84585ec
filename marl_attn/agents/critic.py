"""Kalman temporal differences (Geist & Pietquin, JAIR 39, 2010) over linear features.

The value is V(x) = w . phi(x). Each transition is one Kalman filter step with the weights as
the state: predict F = I, Q = q I; observe z = r with the row H = phi(x) - gamma phi(x')
(phi(x') = 0 at the end of an episode) and noise R = r_var. The innovation y is the TD error
and S its variance. The same filter, with H = phi(x) and z a target, is a Kalman regression
(:meth:`KalmanCritic.regress`), used for the ACL's option values.

``backend="filterpy"`` runs each step through ``filterpy.kalman.KalmanFilter``;
``backend="fast"`` (the default) is the same predict and update written as the rank-one
update they reduce to for a scalar observation (about 5 times faster at 64 features; the
tests check it against filterpy to 1e-10). ``mode="diagonal"`` keeps only the diagonal of P,
for many features (O(n) a step instead of O(n^2); one compiled loop,
:func:`marl_attn.agents.kernels.diagonal_td`).

Features below the smallest normal double (about 2.2e-308; responsibilities far from every
component underflow there) count as 0 in the full filter: a subnormal number costs a
multiplication about a hundred times more, and the full step makes n of them per feature.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.blas import dgemm

from marl_attn.agents import kernels

_TINY = np.finfo(np.float64).tiny  # the smallest normal double
_NONE = np.zeros(0)  # no next features (the diagonal kernel's phi_next)


class KalmanCritic:
    """Linear value weights estimated by a Kalman filter."""

    def __init__(
        self,
        n_features: int,
        gamma: float = 0.9,
        p0: float = 10.0,
        q: float = 1e-4,
        r_var: float = 0.5,
        mode: str = "full",
        backend: str = "fast",
    ):
        if mode not in ("full", "diagonal") or backend not in ("fast", "filterpy"):
            raise ValueError(
                f"critic mode must be 'full' or 'diagonal' and backend 'fast' or 'filterpy'; "
                f"got mode={mode!r}, backend={backend!r}"
            )
        if backend == "filterpy" and mode != "full":
            raise ValueError("the filterpy backend keeps a full covariance: use mode='full'")
        self.n, self.gamma, self.p0, self.q, self.r_var = n_features, gamma, p0, q, r_var
        self.mode, self.backend = mode, backend
        self.w = np.zeros(n_features)
        self.P = np.eye(n_features) * p0 if mode == "full" else np.full(n_features, p0)
        self._kf = None
        self._steps = 0
        if backend == "filterpy":
            from filterpy.kalman import KalmanFilter

            kf = KalmanFilter(dim_x=n_features, dim_z=1)
            kf.F = np.eye(n_features)
            kf.Q = np.eye(n_features) * q
            kf.R = np.array([[r_var]])
            kf.x = self.w.reshape(-1, 1).copy()
            kf.P = self.P.copy()
            self._kf = kf

    def value(self, phi: np.ndarray) -> float:
        k = len(phi)
        return float(self.w[:k] @ phi)

    def td(self, phi: np.ndarray, r: float, phi_next: np.ndarray | None) -> tuple[float, float]:
        """One TD step; returns (TD error, its variance S). ``phi_next`` None: episode end."""
        if len(phi) > self.n or (phi_next is not None and len(phi_next) > self.n):
            raise ValueError(
                f"a critic over {self.n} features got features of length {len(phi)}"
                + ("" if phi_next is None else f" and next features of length {len(phi_next)}")
            )
        if self.mode == "diagonal":  # one compiled loop (it reads phi and phi_next unchecked)
            nxt = _NONE if phi_next is None or self.gamma == 0.0 else phi_next
            return kernels.diagonal_td(self.w, self.P, phi, nxt, self.gamma, self.q,
                                       self.r_var, float(r))  # fmt: skip
        h = np.zeros(self.n)
        h[: len(phi)] = phi
        if phi_next is not None and self.gamma != 0.0:
            h[: len(phi_next)] -= self.gamma * phi_next
        return self._step(h, r)

    def regress(self, phi: np.ndarray, target: float) -> tuple[float, float]:
        """One Kalman regression step of w . phi towards ``target``; returns (error, S): the
        TD step with no next features."""
        return self.td(phi, target, None)

    def _step(self, h: np.ndarray, z: float) -> tuple[float, float]:
        """The full filter's step with the row h (the diagonal one is kernels.diagonal_td)."""
        if self._kf is not None:
            kf = self._kf
            kf.predict()
            kf.update(np.array([[z]]), H=h.reshape(1, -1))
            self.w[:] = kf.x.ravel()
            self.P = kf.P
            return float(kf.y[0, 0]), float(kf.S[0, 0])
        P = self.P
        P.reshape(-1)[:: self.n + 1] += self.q  # predict: P + q I (F = I)
        h[np.abs(h) < _TINY] = 0.0  # no subnormal features (see the module docstring)
        y = z - h @ self.w
        ph = P @ h
        s = float(h @ ph) + self.r_var
        k = ph / s
        self.w += k * y
        # P -= np.outer(k, ph) in place, as a BLAS product with one inner term added to P
        # (P.T is P in Fortran order): each entry is P - round(k_i ph_j), as numpy's (the
        # tests compare), without the (n, n) temporary and in a third of the time.
        P = self.P = dgemm(-1.0, ph[:, None], k[None, :], beta=1.0, c=P.T, overwrite_c=1).T
        self._steps += 1
        if self._steps % 64 == 0:  # keep P symmetric against round-off
            P += P.T
            P *= 0.5
        return float(y), s

    def permute(self, order: np.ndarray, n_used: int) -> None:
        """Follow a mixture's reordering: slot i gets old slot order[i]; slots from
        ``n_used`` on are reset to the prior (weight 0, variance p0)."""
        m = len(order)
        self.w[:m] = self.w[order]
        self.w[n_used:] = 0.0
        if self.mode == "full":
            self.P[:m, :m] = self.P[np.ix_(order, order)]
            self.P[n_used:, :] = 0.0
            self.P[:, n_used:] = 0.0
            idx = np.arange(n_used, self.n)
            self.P[idx, idx] = self.p0
        else:
            self.P[:m] = self.P[order]
            self.P[n_used:] = self.p0
        if self._kf is not None:
            self._kf.x = self.w.reshape(-1, 1).copy()
            self._kf.P = self.P.copy()

    def state(self) -> dict[str, np.ndarray]:
        return {"w": self.w, "P": self.P, "steps": np.array([self._steps])}

    def set_state(self, st: dict[str, np.ndarray]) -> None:
        self.w[:] = st["w"]
        self.P = np.array(st["P"], dtype=float, order="C")  # C order: see _step
        self._steps = int(st["steps"][0]) if "steps" in st else 0
        if self._kf is not None:
            self._kf.x = self.w.reshape(-1, 1).copy()
            self._kf.P = self.P.copy()
