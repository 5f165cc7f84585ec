"""marl_attn: concurrent learning of task and attention control in the decision space.

A PettingZoo environment around a PyBullet E-puck road (Mirian, Firouzi, Nili Ahmadabadi,
Araabi), the paper's learners and its three-phase training.
"""

from marl_attn.scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
__version__ = "0.1.0"
