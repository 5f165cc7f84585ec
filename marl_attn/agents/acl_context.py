"""One attended set of the ACL (a discrete context of its state, paper eq. 6): a Gaussian
soft partition of the continuous part and one Kalman regression of each option's value over
its responsibilities, offset by the option's prior value."""

from __future__ import annotations

import numpy as np

from marl_attn.agents.critic import KalmanCritic
from marl_attn.agents.mixture import Mixture


class Context:
    """One attended set: a soft partition of its state and a value per option."""

    def __init__(self, dim: int, prior: np.ndarray, k_max: int, sigma0: float, p0: float,
                 q: float, r: float):  # fmt: skip
        self.mix = Mixture(dim, k_max=k_max, sigma0=sigma0)
        self.prior = prior  # each option's value before any evidence
        self.q = [KalmanCritic(k_max, gamma=0.0, p0=p0, q=q, r_var=r) for _ in prior]
        # the options' weights as the rows of one matrix (each critic's w is its row, a
        # view; the critics change their weights in place): the values are one product
        self.w = np.stack([c.w for c in self.q])
        for o, c in enumerate(self.q):
            c.w = self.w[o]

    def values(self, f: np.ndarray) -> np.ndarray:
        if self.mix.n == 0:
            return self.prior.copy()
        h = self.mix.responsibilities(f)
        k = len(h)
        return self.w[:, :k] @ h + self.prior  # each c.value(h)

    def regress(self, f: np.ndarray, targets: dict[int, float]) -> None:
        _, d2 = self.mix.maybe_add(f)
        h = self.mix.responsibilities(f, self.mix.log_density(f, d2))
        self.mix.update(f, h)
        for o, y in targets.items():
            self.q[o].regress(h, y - self.prior[o])
