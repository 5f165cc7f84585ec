"""Views of the env for other libraries.

- :class:`SingleAgentEnv` (``single_agent``): one agent of the parallel env as a Gymnasium
  env, the other agents played by given policies (Stable-Baselines3 and other single-agent
  libraries); :class:`ModelAgent` puts a trained single-agent model back as an agent;
  :func:`allowed_acl_action` is the ACL's remap of a masked action.
- :class:`FlatView` (``flat``): the parallel env with Box and Discrete spaces only, the ACL's
  mask in its info (SuperSuit's padding, flattening and vector wrappers, and the trainers
  behind them).

The wrappers know PettingZoo and Gymnasium only: no learning library, no simulator.
"""

from marl_attn.wrappers.flat import FlatView, flat_acl_observation
from marl_attn.wrappers.single_agent import (
    INVALID_ACTIONS,
    ModelAgent,
    SingleAgentEnv,
    allowed_acl_action,
)

__all__ = [
    "INVALID_ACTIONS", "FlatView", "ModelAgent", "SingleAgentEnv", "allowed_acl_action",
    "flat_acl_observation",
]  # fmt: skip
