"""Observation and action spaces of every agent, and how observations are cut from sensing."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from marl_attn.env.fusion import N_ACL_ACTIONS, N_LDES, N_MOTOR
from marl_attn.env.task import LDES

AGENTS = (*LDES, "full_observer", "acl")
VISION_DIM = 4  # road, line, obstacle, grass
IR_DIM = 8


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
                "expertness": spaces.Box(0.0, np.inf, (1,), np.float32),
            }
        )
    raise KeyError(agent)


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
