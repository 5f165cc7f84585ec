"""Observation, action and state spaces of every agent, and how observations are cut from
sensing.

Every Box is finite: observations and beliefs are fractions in [0, 1], expertness is in
[0, 1] (the Bayesian learner's E(x) lies in [0, 1) by construction, so its values are passed
unchanged: the identity is the mapping), and the state is in [0, 1].
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from marl_attn.env.fusion import N_ACL_ACTIONS, N_LDES, N_MOTOR
from marl_attn.env.task import LDES

AGENTS = (*LDES, "full_observer", "acl")
VISION_DIM = 4  # road, line, obstacle, grass
IR_DIM = 8
SENSING_DIM = 6 * VISION_DIM + IR_DIM  # all six regions, then the IR: 32
EXPERTNESS_RANGE = (0.0, 1.0)


def observation_space(agent: str, full_observer_ir: bool = True) -> spaces.Space:
    if agent == "lde_ir":
        return spaces.Box(0.0, 1.0, (IR_DIM,), np.float32)
    if agent.startswith("lde_"):
        return spaces.Box(0.0, 1.0, (VISION_DIM,), np.float32)
    if agent == "full_observer":
        dim = 6 * VISION_DIM + (IR_DIM if full_observer_ir else 0)
        return spaces.Box(0.0, 1.0, (dim,), np.float32)
    if agent == "acl":
        return spaces.Dict(
            {
                "observation": spaces.Box(0.0, 1.0, (N_LDES, N_MOTOR), np.float32),
                "attended": spaces.MultiBinary(N_LDES),
                "action_mask": spaces.Box(0, 1, (N_ACL_ACTIONS,), np.int8),
            }
        )
    raise KeyError(agent)


def action_space(agent: str) -> spaces.Space:
    if agent == "acl":
        return spaces.Discrete(N_ACL_ACTIONS)
    if agent in AGENTS:
        return spaces.Dict(
            {
                "belief": spaces.Box(0.0, 1.0, (N_MOTOR,), np.float32),
                "expertness": spaces.Box(*EXPERTNESS_RANGE, (1,), np.float32),
            }
        )
    raise KeyError(agent)


def state_dim(phase: int) -> int:
    """Length of the global state in ``phase``: the sensing (32), and in phase 3 also the
    ACL's decision (7 x 5 beliefs consulted, then the 7 attended flags): 74."""
    return SENSING_DIM + (N_LDES * N_MOTOR + N_LDES if phase == 3 else 0)


def state_space(phase: int) -> spaces.Box:
    """``Box(0, 1, (state_dim(phase),), float32)``: what ``state()`` returns in ``phase``."""
    return spaces.Box(0.0, 1.0, (state_dim(phase),), np.float32)


def lde_observation(lde_index: int, regions: np.ndarray, ir: np.ndarray) -> np.ndarray:
    """What LDE ``lde_index`` (0 MN .. 5 RF vision, 6 IR) observes."""
    if lde_index == 6:
        return ir.astype(np.float32)
    return regions[lde_index].astype(np.float32)


def full_observation(regions: np.ndarray, ir: np.ndarray, with_ir: bool) -> np.ndarray:
    """All six regions (MN, LN, RN, MF, LF, RF x road, line, obstacle, grass), then IR."""
    flat = regions.reshape(-1)
    if with_ir:
        flat = np.concatenate([flat, ir])
    return flat.astype(np.float32)


def sensing_vector(sensing) -> np.ndarray:
    """(32,) float32: the six regions' fractions, then the IR readings."""
    parts = (sensing.regions.reshape(-1), sensing.ir)
    return np.concatenate(parts, dtype=np.float32, casting="same_kind")


def observe(agents, flat, consultations, full_observer_ir: bool) -> dict:
    """Every live agent's observation: the LDEs' and the full observer's are views of
    ``flat``, a new copy of :func:`sensing_vector` (the values of :func:`lde_observation`
    and :func:`full_observation`); the ACL's its decision (:class:`Consultations`)."""
    obs = {}
    for agent in agents:
        if agent == "acl":
            c = consultations
            obs[agent] = {
                "observation": c.beliefs.copy(),
                "attended": c.attended.copy(),
                "action_mask": c.mask(),
            }
        elif agent == "full_observer":
            obs[agent] = flat if full_observer_ir else flat[: 6 * VISION_DIM]
        elif agent == "lde_ir":
            obs[agent] = flat[6 * VISION_DIM :]
        else:
            i = VISION_DIM * LDES.index(agent)
            obs[agent] = flat[i : i + VISION_DIM]
    return obs


def space_of(spaces_by_agent: dict, agent: str):
    """``spaces_by_agent[agent]``, or a KeyError that lists the agent ids."""
    try:
        return spaces_by_agent[agent]
    except KeyError:
        raise KeyError(f"unknown agent {agent!r}; agents are {', '.join(AGENTS)}") from None
