"""Scenario files: YAML -> a validated, frozen :class:`Scenario`, or one line per problem.

- :mod:`~marl_attn.scenario.models`: the road, robot, camera, obstacles, physics, rewards and
  perception sections (pydantic, unknown keys rejected);
- :mod:`~marl_attn.scenario.recipe`: the training recipe (``learner``, ``phases``);
- :mod:`~marl_attn.scenario.checks`: geometric checks no single field can make;
- :mod:`~marl_attn.scenario.messages`: pydantic's errors as one line each;
- :mod:`~marl_attn.scenario.io`: reading files, overrides, ``validate_files``;
- :mod:`~marl_attn.scenario.bundled`: the scenarios shipped in the top-level ``scenarios/``.

``load_scenario("paper")`` loads a bundled scenario by name, ``load_scenario(path)`` a file.
"""

from marl_attn.scenario.base import ScenarioError
from marl_attn.scenario.bundled import bundled_dir, bundled_scenarios
from marl_attn.scenario.io import load_scenario, validate_files
from marl_attn.scenario.models import FIXED_START, LDE_NAMES, Scenario
from marl_attn.scenario.recipe import ACLHyper, Corrections, Learner, LearnerHyper, Phases, Quick

__all__ = [
    "FIXED_START", "LDE_NAMES", "ACLHyper", "Corrections", "Learner", "LearnerHyper", "Phases",
    "Quick", "Scenario", "ScenarioError", "bundled_dir", "bundled_scenarios", "load_scenario",
    "validate_files",
]  # fmt: skip
