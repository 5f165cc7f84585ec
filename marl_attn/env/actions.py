"""The env's check of the live agents' actions, and its invalid-action policy.

:func:`check_actions` (called by :mod:`marl_attn.env.road_env` every step) returns a
:class:`Checked`: every decider's ``(belief, expertness)`` ready for fusion, the ACL's
executed action, and the agents whose action the policy fixed. Under the policy
(``invalid_action=``):

- ``"remap"`` (the default): a belief or expertness outside its Box [0, 1] is clipped into it
  (the belief then normalised); a masked ACL action is replaced by :func:`remap_acl_action`.
  Each such agent is counted (infos' ``invalid_actions`` and ``invalid_agents``).
- ``"raise"``: either is a ValueError that names the agent, the value and the space.

In both modes a malformed action is a ValueError naming the agent, never fixed: a missing
key, a wrong shape, NaN or infinity, a string or a bool where a number is due (a string is
never read as a number), an ACL action that is not an integer 0..11.

The common case is one vectorised pass over every decider's ``{"belief", "expertness"}``;
only when it fails are the agents checked one at a time, so a message names the first
wrong one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import marl_attn.env.fusion as fz
from marl_attn.env.spaces import AGENTS, EXPERTNESS_RANGE
from marl_attn.env.task import LDES
from marl_attn.world.epuck import MOTOR_ACTIONS

INVALID_ACTIONS = ("remap", "raise")
_HIGH = 1.0 + 1e-6  # a belief's values may exceed 1 by float rounding
_NUMERIC = frozenset("fiu")  # numpy kinds of numbers: float, signed, unsigned (no bool)


class Checked:
    """One step's actions as the env uses them."""

    __slots__ = ("beliefs", "expertness", "deciders", "acl", "fixed")

    def __init__(self, beliefs, expertness, deciders, acl, fixed):
        #: (deciders, 5) float64 beliefs, each row normalised; row i is ``deciders[i]``'s
        self.beliefs = beliefs
        #: each decider's expertness in [0, 1] (floats)
        self.expertness = expertness
        self.deciders = deciders
        #: the ACL's executed action 0..11 (-1 outside phase 3)
        self.acl = acl
        #: the agents whose action the invalid-action policy fixed, in the env's agent order
        self.fixed = fixed

    @property
    def decisions(self) -> dict:
        """{decider: (its row of ``beliefs``, its expertness)}, for fusion."""
        b, e = self.beliefs, self.expertness
        return {a: (b[i], e[i]) for i, a in enumerate(self.deciders)}


@njit(cache=True)
def _in_bounds_normalised(beliefs, expertness, high, lo, hi):
    """(ok, beliefs as float64 rows each divided by its sum, expertness as float64): ok is
    False when a belief value is outside [0, ``high``] or an expertness outside [lo, hi]
    (NaN included). The same numbers as numpy's ``b / b.sum(axis=1)[:, None]``: a row's
    sum runs left to right from 0, as numpy's does for rows this short, and an all-zero row
    is uniform."""
    n, m = beliefs.shape
    out = np.empty((n, m))
    e = np.empty(expertness.shape[0])
    for i in range(expertness.shape[0]):
        v = np.float64(expertness[i])
        if not (v >= lo and v <= hi):
            return False, out, e
        e[i] = v
    for i in range(n):
        s = 0.0
        for j in range(m):
            v = np.float64(beliefs[i, j])
            if not (v >= 0.0 and v <= high):
                return False, out, e
            out[i, j] = v
            s += v
        if s > 0.0:
            for j in range(m):
                out[i, j] = out[i, j] / s
        else:
            for j in range(m):
                out[i, j] = 1.0 / m
    return True, out, e


def _compiled(a: np.ndarray) -> np.ndarray:
    """``a`` in a dtype the kernel is compiled for (float32 as agents send, else float64)."""
    return a if a.dtype == np.float32 or a.dtype == np.float64 else a.astype(np.float64)


def check_invalid_action(policy) -> str:
    if policy not in INVALID_ACTIONS:
        raise ValueError(f"invalid_action must be one of {INVALID_ACTIONS}, got {policy!r}")
    return policy


def check_phase(phase) -> int:
    if phase not in (1, 2, 3) or isinstance(phase, bool):
        raise ValueError(f"phase must be 1, 2 or 3, got {phase!r}")
    return int(phase)


def check_seed(seed) -> int | None:
    """None or a non-negative int (as Gymnasium's ``np_random``), else one ValueError."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    return int(seed)


def check_actions(env, actions) -> Checked:
    """Validate every live agent's action under ``env.invalid_action`` (see the module)."""
    if not isinstance(actions, dict):
        raise TypeError(f"actions must be a dict keyed by agent id, got {type(actions)}")
    if actions.keys() != env._live:
        _check_keys(env, actions)
    deciders = env._deciders
    n = len(deciders)
    try:
        acts = [actions[a] for a in deciders]
        parts = [a["belief"] for a in acts]
        parts_e = [a["expertness"] for a in acts]
        # numpy arrays of numbers only (np.array would read a list of bools among them as
        # numbers); anything else goes one agent at a time. Each act has both keys (indexed
        # above): 2 n keys in all means no other key.
        ok = {x.dtype.kind for x in parts} | {x.dtype.kind for x in parts_e} <= _NUMERIC
        if ok:
            beliefs, expert = np.array(parts), np.array(parts_e)
            ok = (
                beliefs.shape == (n, fz.N_MOTOR)
                and expert.size == n
                and sum(map(len, acts)) == 2 * n
            )
    except (TypeError, ValueError, KeyError, IndexError, AttributeError):
        ok = False
    fixed: list = []
    if ok:
        ok, beliefs, expert = _in_bounds_normalised(
            _compiled(beliefs), _compiled(expert.reshape(-1)), _HIGH, *EXPERTNESS_RANGE
        )
    if ok:
        expert = expert.tolist()
    else:  # one agent at a time: says which is wrong, or fixes it
        remap = env.invalid_action == "remap"
        rows = []
        expert = []
        for agent in deciders:
            b, e, bad = _check_decision(env, agent, actions[agent], remap)
            rows.append(b)
            expert.append(e)
            if bad:
                fixed.append(agent)
        beliefs = np.array(rows, dtype=np.float64).reshape(n, fz.N_MOTOR)
    acl = -1
    if "acl" in actions:
        acl, bad = _check_acl(env, actions["acl"])
        if bad:
            fixed.append("acl")
    return Checked(beliefs, expert, deciders, acl, fixed)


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


def _numbers(agent: str, what: str, value, space) -> np.ndarray:
    """``value`` as a float64 array, or the error: a string or a bool is not a number."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{agent}: {what} {value!r} is not numbers; expected {space}") from None
    if raw.dtype.kind not in _NUMERIC:
        raise ValueError(
            f"{agent}: {what} {value!r} holds {fz._kind(raw)}, not numbers; expected {space}"
        )
    return raw.astype(np.float64)


def _check_decision(env, agent, act, remap: bool) -> tuple[np.ndarray, float, bool]:
    """One agent's (belief, expertness, fixed), or the error that says what is wrong."""
    space = env._act_spaces[agent]
    if not isinstance(act, dict) or set(act) != {"belief", "expertness"}:
        raise ValueError(
            f"{agent}: action must be a dict with 'belief' and 'expertness', got {act!r}; "
            f"expected {space}"
        )
    b = _numbers(agent, "belief", act["belief"], space["belief"])
    fixed = False
    if b.size == fz.N_MOTOR and np.isfinite(b).all() and (b.min() < 0.0 or b.max() > _HIGH):
        if not remap:
            raise ValueError(
                f"{agent}: belief {b.reshape(-1).tolist()} is outside {space['belief']}"
            )
        b, fixed = np.clip(b, 0.0, 1.0), True
    try:
        belief = fz.normalise_belief(agent, b, high=_HIGH)
    except ValueError as err:
        raise ValueError(f"{err}; expected {space['belief']}") from None
    e = _numbers(agent, "expertness", act["expertness"], space["expertness"])
    e = fz.check_expertness(agent, e)
    lo, hi = EXPERTNESS_RANGE
    if not lo <= e <= hi:
        if not remap:
            raise ValueError(f"{agent}: expertness {e} is outside {space['expertness']}")
        e, fixed = min(max(e, lo), hi), True
    return belief, e, fixed


def _show(act) -> str:
    """An action as a message shows it: numpy scalars and 1-element arrays as their value."""
    if isinstance(act, np.generic | np.ndarray) and np.size(act) == 1:
        return repr(np.asarray(act).reshape(-1)[0].item())
    return repr(act)


def acl_action_index(act) -> int:
    """An ACL action as an int 0..11, or the one-line error (a string, a bool, infinity, a
    fraction, a value outside Discrete(12)); a numpy scalar or one-element array is read."""
    value = act
    if isinstance(act, np.ndarray) and act.size == 1:
        value = act.reshape(-1)[0]
    if isinstance(value, bool | np.bool_):
        raise ValueError(f"acl: action {_show(act)} is a bool; expected an integer in Discrete(12)")
    if isinstance(value, int | np.integer):
        a = int(value)
    elif isinstance(value, float | np.floating):
        if not math.isfinite(value) or value != int(value):
            raise ValueError(
                f"acl: action {_show(act)} is not an integer; expected an integer in Discrete(12)"
            )
        a = int(value)
    else:
        raise ValueError(
            f"acl: action {_show(act)} ({type(act).__name__}) is not in Discrete(12); "
            "expected an integer 0..11"
        )
    if not 0 <= a < fz.N_ACL_ACTIONS:
        raise ValueError(f"acl: action {_show(act)} is not in Discrete(12); expected 0..11")
    return a


def remap_acl_action(a: int, mask, attended, beliefs) -> int:
    """The allowed ACL action that action ``a`` stands for.

    An allowed action is itself. A masked one: when no motor action is allowed (a decision's
    forced first look, the gist), the first allowed action (the gist's next consultation);
    else (a second look at an LDE already consulted in this decision: it tells nothing new)
    the motor action 7-11 that the product of the beliefs consulted so far prefers (uniform,
    so ``fast``, when none was).

    Args:
        a: an action 0..11.
        mask: the (12,) action mask (non-zero: allowed).
        attended: the (7,) attended flags of the decision.
        beliefs: the (7, 5) beliefs of the decision (rows of attended LDEs used).
    """
    if mask[a]:
        return a
    if not np.any(mask[fz.N_LDES :]):
        return int(np.flatnonzero(mask)[0])
    rows = np.asarray(beliefs)[np.asarray(attended, dtype=bool)]
    return fz.N_LDES + int(np.argmax(fz.product_of_beliefs(rows)))


def _check_acl(env, act) -> tuple[int, bool]:
    """(the executed ACL action, whether the policy remapped it), or the error."""
    a = acl_action_index(act)
    c = env.consultations
    if c.allows(a):
        return a, False
    if env.invalid_action == "remap":
        return remap_acl_action(a, c.mask(), c.attended, c.beliefs), True
    mask = c.mask()
    what = f"consult {LDES[a]}" if a < fz.N_LDES else f"motor {MOTOR_ACTIONS[a - 7]}"
    allowed = [int(i) for i in np.flatnonzero(mask)]
    why = (
        "each decision starts with the gist"
        if c.forced
        else f"{LDES[a]} was already consulted in this decision"
    )
    raise ValueError(f"acl: action {a} ({what}) is masked: {why}; allowed: {allowed}")
