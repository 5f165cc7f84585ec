"""The env's check of the live agents' actions: the error that says which agent is wrong and
why, or the decisions ready for fusion (:mod:`marl_attn.env.road_env` calls it every step).

The common case is one vectorised pass over every decider's ``{"belief", "expertness"}``;
only when it fails are the agents checked one at a time, so the message names the first
wrong one.
"""

from __future__ import annotations

import numpy as np

import marl_attn.env.fusion as fz
from marl_attn.env.spaces import AGENTS
from marl_attn.env.task import LDES
from marl_attn.world.epuck import MOTOR_ACTIONS


def check_actions(env, actions) -> dict:
    """Validate every live agent's action; return {agent: (belief, expertness)}."""
    if not isinstance(actions, dict):
        raise TypeError(f"actions must be a dict keyed by agent id, got {type(actions)}")
    live = env.agents
    if len(actions) != len(live) or any(a not in actions for a in live):
        _check_keys(env, actions)
    deciders = env._deciders
    try:
        acts = [actions[a] for a in deciders]
        beliefs = np.array([a["belief"] for a in acts], dtype=np.float64)
        expert = np.array([a["expertness"] for a in acts], dtype=np.float64)
        ok = (
            len(acts[0]) == 2
            and all(len(a) == 2 for a in acts)
            and beliefs.shape == (len(deciders), fz.N_MOTOR)
            and expert.size == len(deciders)
        )
    except (TypeError, ValueError, KeyError, IndexError):
        ok = False
    if ok:
        total = beliefs.sum(axis=1)
        ok = (
            np.isfinite(total).all()
            and beliefs.min() >= 0.0
            and beliefs.max() <= 1.0 + 1e-6
            and np.isfinite(expert).all()
            and expert.min() >= 0.0
        )
    if not ok:  # one agent at a time: says which is wrong, or accepts odd shapes
        decisions = {a: _check_decision(env, a, actions[a]) for a in deciders}
        if "acl" in actions:
            _check_acl(env, actions["acl"])
        return decisions
    zero = total <= 0.0
    if zero.any():
        beliefs[zero] = 1.0
        total[zero] = fz.N_MOTOR
    beliefs /= total[:, None]
    if "acl" in actions:
        _check_acl(env, actions["acl"])
    expert = expert.reshape(-1).tolist()
    return {a: (beliefs[i], expert[i]) for i, a in enumerate(deciders)}

def _check_keys(env, actions) -> None:
    live = set(env.agents)
    for key in actions:
        if key not in live:
            why = (
                "is not an agent" if key not in AGENTS else f"is not live in phase {env.phase}"
            )
            raise KeyError(f"action for {key!r}, which {why}; live agents: {env.agents}")
    for agent in env.agents:
        if agent not in actions:
            raise KeyError(
                f"no action for {agent!r}; expected one in {env._act_spaces[agent]}"
            )

def _check_decision(env, agent, act) -> tuple[np.ndarray, float]:
    """One agent's (belief, expertness), or the error that says what is wrong with it."""
    space = env._act_spaces[agent]
    if not isinstance(act, dict) or set(act) != {"belief", "expertness"}:
        raise ValueError(
            f"{agent}: action must be a dict with 'belief' and 'expertness', got {act!r}; "
            f"expected {space}"
        )
    try:
        belief = fz.normalise_belief(agent, act["belief"], high=1.0 + 1e-6)
    except ValueError as err:
        raise ValueError(f"{err}; expected {space['belief']}") from None
    e = fz.check_expertness(agent, act["expertness"])
    if e < 0:
        raise ValueError(f"{agent}: expertness {e} is outside {space['expertness']}")
    return belief, e

def _check_acl(env, act) -> None:
    try:
        a = int(act)
    except (TypeError, ValueError):
        raise ValueError(f"acl: action {act!r} is not in Discrete(12)") from None
    if a != act or not 0 <= a < fz.N_ACL_ACTIONS:
        raise ValueError(f"acl: action {act!r} is not in Discrete(12)")
    mask = env.consultations.mask()
    if not mask[a]:
        what = f"consult {LDES[a]}" if a < fz.N_LDES else f"motor {MOTOR_ACTIONS[a - 7]}"
        allowed = [int(i) for i in np.flatnonzero(mask)]
        why = (
            "each decision starts with the gist"
            if env.consultations.forced
            else f"{LDES[a]} was already consulted in this decision"
        )
        raise ValueError(f"acl: action {a} ({what}) is masked: {why}; allowed: {allowed}")
