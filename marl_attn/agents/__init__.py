"""Policies that plug into the env: the paper's Bayesian learner and the LDE, full-observer and
ACL agents. Nothing here imports the simulator: agents see observations, rewards and infos.

- :class:`BayesianPartitionLearner` (:mod:`~marl_attn.agents.learner`): a Gaussian soft
  partition of the input space (:mod:`~marl_attn.agents.mixture`) with a Kalman TD critic
  (:mod:`~marl_attn.agents.critic`) and an eq. (9) belief over the motor actions; its inner
  loops are compiled (:mod:`~marl_attn.agents.kernels`);
- :class:`LDEAgent` (:mod:`~marl_attn.agents.lde`): an LDE or the full observer (belief and
  expertness);
- :class:`ACLAgent` (:mod:`~marl_attn.agents.acl`): the attention control learner over the
  decision space;
- :func:`default_agents`: the nine agents of a scenario; :class:`Agent`: the protocol any
  plugged policy follows.
"""

from marl_attn.agents.acl import ACLAgent
from marl_attn.agents.critic import KalmanCritic
from marl_attn.agents.factory import default_agents
from marl_attn.agents.lde import LDEAgent
from marl_attn.agents.learner import BayesianPartitionLearner, LearnerParams
from marl_attn.agents.mixture import Mixture
from marl_attn.agents.protocol import Agent

__all__ = [
    "ACLAgent", "Agent", "BayesianPartitionLearner", "KalmanCritic", "LDEAgent",
    "LearnerParams", "Mixture", "default_agents",
]  # fmt: skip
