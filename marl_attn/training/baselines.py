"""Baseline policies that show what learned attention is worth (issue 5's comparison).

- :class:`RandomDriver`: a full observer that prefers a random motor action each step.
- :class:`FixedConsultations`: an ACL that consults a fixed, a-priori set of LDEs every
  decision (the gist first when there is one), then acts on the product of their beliefs.
- :class:`RandomConsultations`: an ACL that consults a random set of LDEs whose size averages
  a given count, then acts on the product of their beliefs.

Both take ``fusion``: a function of the consulted beliefs' rows to a fused belief (the ACL's
own, :meth:`marl_attn.agents.acl.ACLAgent.product`, so that a baseline differs from the ACL
in whom it consults only); by default their normalised product.

They follow the agent protocol; ``learn`` does nothing and ``save`` writes their settings.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from marl_attn.env.fusion import N_LDES, N_MOTOR, product_of_beliefs
from marl_attn.env.task import LDES


class _Fixed:
    def learn(self, *args, **kwargs) -> None:
        return None

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps({"baseline": type(self).__name__}))
        return path

    def load(self, path):
        return self


class RandomDriver(_Fixed):
    """A belief that is one random motor action (with full expertness)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def act(self, observation, info=None) -> dict:
        b = np.zeros(N_MOTOR, dtype=np.float32)
        b[self.rng.integers(N_MOTOR)] = 1.0
        return {"belief": b, "expertness": np.ones(1, dtype=np.float32)}


plain_product = product_of_beliefs  # the default fusion: the normalised product, no prior


def _act_on_product(observation, fusion=plain_product) -> int:
    att = np.asarray(observation["attended"], dtype=bool)
    rows = np.asarray(observation["observation"])[att]
    return N_LDES + int(np.argmax(fusion(rows)))


class FixedConsultations(_Fixed):
    """Consult ``ldes`` (ids or indices) in order every decision, then act on their product."""

    def __init__(self, ldes=("lde_mn", "lde_mf", "lde_ir"), fusion=plain_product):
        self.order = [LDES.index(x) if isinstance(x, str) else int(x) for x in ldes]
        self.fusion = fusion

    def act(self, observation, info=None) -> int:
        mask = np.asarray(observation["action_mask"])
        if not mask[N_LDES:].any():
            return int(np.flatnonzero(mask)[0])  # the forced gist
        att = np.asarray(observation["attended"])
        for i in self.order:
            if not att[i] and mask[i]:
                return i
        return _act_on_product(observation, self.fusion)


class RandomConsultations(_Fixed):
    """Consult random LDEs, ``mean_count`` a decision on average (gist included)."""

    def __init__(self, mean_count: float, seed: int = 0, fusion=plain_product):
        self.mean_count = float(mean_count)
        self.fusion = fusion
        self.rng = np.random.default_rng(seed)
        self._target = None

    def act(self, observation, info=None) -> int:
        mask = np.asarray(observation["action_mask"])
        if not mask[N_LDES:].any():
            return int(np.flatnonzero(mask)[0])  # the forced gist
        done = int(np.asarray(observation["attended"]).sum())
        if self._target is None:  # a new decision: draw its number of consultations
            base = int(np.floor(self.mean_count))
            self._target = base + int(self.rng.random() < self.mean_count - base)
        free = np.flatnonzero(mask[:N_LDES])
        if done < self._target and len(free):
            return int(self.rng.choice(free))
        self._target = None
        return _act_on_product(observation, self.fusion)
