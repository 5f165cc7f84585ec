"""The LDE and full-observer agents: a Bayesian partition learner over one part of the senses.

Acting: the action is ``{"belief": P(a | x) (eq. 9), "expertness": [E(x)]}``. Learning, on
motor steps only (``info["motor_step"]``): the executed motor action ``info["motor_action"]``
with the motor reward. When the advisor chose it (phase 1, or a correction) it counts as a
demonstration (u = 1) at the rate ``demo_eta``; otherwise the TD-derived update weight is
used at the much smaller ``rl_eta``, because unanchored learning after the demonstration was
seen to erode what it taught (reference/learner.md, round 2). When a perturbation overrode
the advisor (``info["advisor_action"]`` differs from the executed action), the advisor's
choice is imitated as well: that is how the learners see the way back to the lane.
"""

from __future__ import annotations

import numpy as np

from marl_attn.agents.learner import BayesianPartitionLearner
from marl_attn.env.fusion import product_of_beliefs
from marl_attn.env.infos import advisor_label

N_MOTOR = 5
ENSEMBLE_BOOST = 1.0  # the share of a lesson that is product-aware, unless the scenario says

#: Defaults per kind of agent (reference/learner.md, round 2): small components for the
#: concentrated colour fractions, wider for IR, many components for the full observer.
DEFAULTS = {
    "vision": {"sigma0": 0.04, "k_max": 120},
    "ir": {"sigma0": 0.08, "k_max": 120},
    "full_observer": {"sigma0": 0.05, "k_max": 600},
}


class LDEAgent:
    """A Local Decision Expert (or the full observer): one learner over its observation."""

    def __init__(
        self,
        dim: int,
        seed: int | None = 0,
        demo_eta: float = 0.5,
        rl_eta: float = 0.02,
        learn_in_phase3: bool = True,
        ensemble_boost: float = ENSEMBLE_BOOST,
        ensemble_contrast: float = 1.0,
        is_full_observer: bool = False,
        agent: str | None = None,
        kind: str | None = None,
        **hyperparameters,
    ):
        """``agent``, ``kind``: whose agent this is (``lde_mn``, ``vision``; default None and
        ``lde`` or ``full_observer``), recorded in its file and checked when loading one."""
        self.agent = agent
        self.kind = kind or ("full_observer" if is_full_observer else "lde")
        self.learner = BayesianPartitionLearner(dim, N_MOTOR, seed=seed, **hyperparameters)
        self.demo_eta, self.rl_eta = demo_eta, rl_eta
        self.learn_in_phase3 = learn_in_phase3
        if not (0.0 <= ensemble_boost <= 1.0 and 0.0 <= ensemble_contrast <= 1.0):
            raise ValueError(
                f"ensemble_boost and ensemble_contrast must lie in [0, 1], got "
                f"{ensemble_boost} and {ensemble_contrast}"
            )
        self.ensemble_boost, self.ensemble_contrast = ensemble_boost, ensemble_contrast
        self.is_full_observer = is_full_observer
        self._out: tuple | None = None  # (the learner's kept belief, act's two arrays)

    @classmethod
    def for_agent(cls, agent: str, dim: int, seed: int | None = 0, **overrides) -> LDEAgent:
        kind = {"lde_ir": "ir", "full_observer": "full_observer"}.get(agent, "vision")
        overrides = {**DEFAULTS[kind], **overrides, "is_full_observer": kind == "full_observer",
                     "agent": agent, "kind": kind}  # fmt: skip
        return cls(dim, seed=seed, **overrides)

    def act(self, observation, info=None) -> dict:
        kept = self.learner.kept_belief_expertness(observation)
        out = self._out
        if out is None or out[0] is not kept:  # asked again at the same input: the same
            _, belief, expertness = kept
            out = self._out = (
                kept, belief.astype(np.float32), np.array([expertness], dtype=np.float32)
            )
        return {"belief": out[1].copy(), "expertness": out[2].copy()}

    def learn(self, observation, action, reward, next_observation, terminated, truncated, info):
        if not info.get("motor_step"):
            return
        if info.get("phase") == 3 and not self.learn_in_phase3:
            return
        executed = int(info["motor_action"])
        label = advisor_label(info)
        demonstrated = info.get("chosen_by") == "advisor"
        boost = self._boost(info, label)
        if boost is not None:
            # Ensemble-aware imitation (see the class docstring): the lesson weighs in
            # proportion to how wrong the product of all LDEs' beliefs was.
            u, against = boost
            self.learner.imitate(observation, int(label), eta=self.demo_eta, u=u,
                                 against=against)  # fmt: skip
            if demonstrated:
                self._count_visit(observation, float(reward), next_observation, terminated)
                return
        elif label is not None and not demonstrated:
            # The advisor was overridden (a perturbation): its choice is still the lesson.
            self.learner.imitate(observation, int(label), eta=self.demo_eta)
        self.learner.update(
            observation,
            executed,
            float(reward),
            next_observation,
            bool(terminated),
            demonstrated=demonstrated,
            eta=self.demo_eta if demonstrated else self.rl_eta,
        )

    def _boost(self, info, label):
        """(u, against) of an ensemble-aware imitation, or None (plain imitation)."""
        if self.ensemble_boost <= 0.0 or label is None or self.is_full_observer:
            return None
        beliefs = info.get("lde_beliefs")
        if beliefs is None:
            return None
        fused = _product(beliefs)
        b = self.ensemble_boost
        label = int(label)
        u = (1.0 - b) + b * (1.0 - fused[label])
        against = b * fused * self.ensemble_contrast
        against[label] = 0.0
        return u, against

    def _count_visit(self, observation, reward, next_observation, terminated) -> None:
        """The critic and the reward sums (expertness) learn from a demonstrated step whose
        association was already done by :meth:`_boost`'s imitation."""
        lr = self.learner
        h = lr.responsibilities(observation)
        h_next = None if terminated else lr.responsibilities(next_observation)
        lr.critic.td(h, reward, h_next)
        lr.add_rewards(h, reward)

    def save(self, path):
        """The learner's file, recording this agent's id, kind and input size."""
        return self.learner.save(path, owner={"agent": self.agent, "kind": self.kind})

    def load(self, path) -> LDEAgent:
        """The learner of a file of this agent (same id, kind and input size; else a
        :class:`~marl_attn.npz_files.RunFileError`)."""
        expect = {"agent": self.agent, "kind": self.kind, "input_size": self.learner.dim}
        self.learner = BayesianPartitionLearner.load(path, expect=expect)
        return self


_last_product: tuple = (None, None)  # (key of the beliefs, their product): the last asked


def _product(beliefs) -> np.ndarray:
    """``product_of_beliefs(beliefs)``, computed once for the seven LDEs that learn from the
    same step's beliefs (read-only)."""
    global _last_product
    b = np.asarray(beliefs)
    key = (b.dtype.str, b.shape, b.tobytes())
    if _last_product[0] != key:
        fused = product_of_beliefs(b)
        fused.flags.writeable = False
        _last_product = (key, fused)
    return _last_product[1]
