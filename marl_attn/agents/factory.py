"""The default agents for a scenario: Bayesian LDEs, full observer and ACL, with the
hyperparameters of the scenario's ``learner`` section."""

from __future__ import annotations

from marl_attn.agents.acl import ACLAgent
from marl_attn.agents.lde import LDEAgent
from marl_attn.env.spaces import AGENTS, observation_space

LDE_DIMS = {"lde_ir": 8}


def default_agents(scenario, seed: int = 0, agents=None) -> dict:
    """{agent id: agent} for the given ids (default: all nine), seeded ``seed + index``."""
    ids = list(AGENTS if agents is None else agents)
    lrn = scenario.learner
    out = {}
    for i, agent in enumerate(ids):
        if agent == "acl":
            out[agent] = ACLAgent.for_scenario(scenario, seed=seed + i, **lrn.acl.given())
            continue
        space = observation_space(agent, scenario.perception.full_observer_ir)
        hyper = lrn.full_observer.given() if agent == "full_observer" else lrn.lde_hyper(agent)
        out[agent] = LDEAgent.for_agent(agent, space.shape[0], seed=seed + i, **hyper)
    return out
