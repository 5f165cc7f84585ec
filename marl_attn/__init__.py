"""marl_attn: concurrent learning of task and attention control in the decision space.

A PettingZoo environment around a PyBullet E-puck road (Mirian, Firouzi, Nili Ahmadabadi,
Araabi), the paper's learners and its three-phase training.

``marl_attn.parallel_env(...)`` is the ParallelEnv, ``marl_attn.env(...)`` the AEC version
(order enforced), ``marl_attn.raw_env(...)`` the AEC version without wrappers (PettingZoo's
module pattern; the env itself lives in :mod:`marl_attn.road_env`, so that no submodule
shadows the ``env`` function). The env modules load on first use, so that
``marl-attn validate`` does not load PyBullet.
"""

from marl_attn.scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "env", "load_scenario", "parallel_env", "raw_env"]
__version__ = "0.1.0"


def parallel_env(*args, **kwargs):
    """The ParallelEnv (see :mod:`marl_attn.env` for agents, spaces and arguments)."""
    from marl_attn.road_env import RoadParallelEnv

    return RoadParallelEnv(*args, **kwargs)


def raw_env(*args, **kwargs):
    """The AEC version, unwrapped: ``parallel_to_aec_wrapper(parallel_env(...))``."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(*args, **kwargs))


def env(*args, **kwargs):
    """The AEC version with PettingZoo's order enforcing wrapper."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    return OrderEnforcingWrapper(raw_env(*args, **kwargs))
