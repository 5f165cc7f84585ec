"""The PettingZoo environment: the E-puck road as a ParallelEnv (and AEC through ``env()``).

PettingZoo's module pattern: ``parallel_env(...)`` is the ParallelEnv
(:class:`~marl_attn.env.road_env.RoadParallelEnv`), ``env(...)`` the AEC version with the
order-enforcing wrapper, ``raw_env(...)`` the AEC version without it::

    from marl_attn import env as road
    par = road.parallel_env("paper", phase=3)
    aec = road.env("paper", phase=3)

- :mod:`~marl_attn.env.road_env`: agents, phases, episode ends, infos (its docstring is the
  env's documentation page);
- :mod:`~marl_attn.env.spaces`: every agent's observation and action space;
- :mod:`~marl_attn.env.task`: motor actions, the motor reward, perceptual costs, situations;
- :mod:`~marl_attn.env.fusion`: the advisor, max-expertness, ACL consultation and product;
- :mod:`~marl_attn.env.motor`: phase 1's drive by the advisor, the labels and corrections;
- :mod:`~marl_attn.env.actions`: the check of the live agents' actions, the invalid-action
  policy, the checks of phases and seeds;
- :mod:`~marl_attn.env.infos`: the infos' keys and types;
- :mod:`~marl_attn.env.render`: rgb frames and the GUI camera.

The decision-space modules (spaces, task, fusion) load without PyBullet; the env class loads
on first use.
"""

from marl_attn.env import fusion
from marl_attn.env.spaces import AGENTS, action_space, observation_space
from marl_attn.env.task import LDES, SITUATIONS, VISION_LDES
from marl_attn.world.epuck import MOTOR_ACTIONS

__all__ = [
    "AGENTS", "LDES", "MOTOR_ACTIONS", "SITUATIONS", "VISION_LDES", "RoadParallelEnv",
    "action_space", "env", "fusion", "observation_space", "parallel_env", "raw_env",
]  # fmt: skip


def parallel_env(*args, **kwargs):
    """The ParallelEnv: ``RoadParallelEnv(scenario="paper", phase=1, ...)``."""
    from marl_attn.env.road_env import RoadParallelEnv

    return RoadParallelEnv(*args, **kwargs)


def raw_env(*args, **kwargs):
    """The AEC version, unwrapped: ``parallel_to_aec_wrapper(parallel_env(...))``."""
    from pettingzoo.utils.conversions import parallel_to_aec_wrapper

    return parallel_to_aec_wrapper(parallel_env(*args, **kwargs))


def env(*args, **kwargs):
    """The AEC version with PettingZoo's order enforcing wrapper."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    return OrderEnforcingWrapper(raw_env(*args, **kwargs))


def __getattr__(name: str):
    # the env class loads on first use (it brings the advisors and PyBullet)
    if name == "RoadParallelEnv":
        from marl_attn.env.road_env import RoadParallelEnv

        return RoadParallelEnv
    raise AttributeError(f"module 'marl_attn.env' has no attribute {name!r}")
