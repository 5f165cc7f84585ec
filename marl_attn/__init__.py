"""marl_attn: concurrent learning of task and attention control in the decision space.

A PettingZoo environment around a PyBullet E-puck road (Mirian, Firouzi, Nili Ahmadabadi,
Araabi), the paper's learners and its three-phase training.

``marl_attn.parallel_env(...)`` is the ParallelEnv and ``marl_attn.raw_env(...)`` the AEC
version without wrappers; :mod:`marl_attn.env` is PettingZoo's env module (``env()``,
``parallel_env()``, ``raw_env()``). The subpackages are the layers, each importing only those
below it: :mod:`~marl_attn.cli`, :mod:`~marl_attn.experiments`, :mod:`~marl_attn.training`,
:mod:`~marl_attn.analysis`, :mod:`~marl_attn.agents`, :mod:`~marl_attn.env`,
:mod:`~marl_attn.advisors`, :mod:`~marl_attn.world` and :mod:`~marl_attn.scenario`.
Nothing here loads PyBullet: ``marl-attn validate`` stays light.
"""

from marl_attn.scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parallel_env", "raw_env"]
__version__ = "0.1.0"


def parallel_env(*args, **kwargs):
    """The ParallelEnv (see :mod:`marl_attn.env.road_env` for agents, spaces and arguments)."""
    from marl_attn.env import parallel_env

    return parallel_env(*args, **kwargs)


def raw_env(*args, **kwargs):
    """The AEC version, unwrapped (``marl_attn.env.env(...)`` adds the order enforcing)."""
    from marl_attn.env import raw_env

    return raw_env(*args, **kwargs)
