"""The parallel env with plain spaces: every agent's observation a Box, its action a Box or a
Discrete, for libraries that take no Dict space (SuperSuit's padding, flattening and vector
wrappers, Stable-Baselines3 through them, Tianshou and the like).

``FlatView(marl_attn.parallel_env(...))`` is a PettingZoo ``ParallelEnv``:

- LDEs and ``full_observer``: the env's observation Box (4, 8 or 32 fractions in [0, 1]);
  the action ``Box(0, 1, (6,), float32)``: the belief over fast, left, right, medium, slow,
  then the expertness.
- ``acl``: the observation ``Box(0, 1, (54,), float32)``: the (7, 5) consulted beliefs row
  by row, the 7 attended flags, the 12 action-mask flags; the action ``Discrete(12)`` as in
  the env or, with ``acl_action="box"``, ``Box(0, 1, (12,), float32)`` scores: the allowed
  action of the highest score runs (ties: the first).

With ``Discrete(12)`` the ACL's mask also follows PettingZoo's info convention: the ACL's
info (a copy of the env's, the other agents keep theirs) holds ``action_mask``, (12,) int8,
which PettingZoo's checkers and samplers read. A masked action gets the env's
invalid-action policy. ``acl_action="box"`` gives every agent of phase 3 a Box action, so
that SuperSuit's ``pad_action_space_v0`` (which needs one kind of space) applies; it has no
masked actions to remap.

An LDE's action may also be given in the env's form (``{"belief", "expertness"}``), so the
project's Bayesian agents play in the view beside a library's. Rewards, terminations,
truncations, ``state()`` / ``state_space``, rendering and the env's other attributes
(``scenario``, ``phase`` ...) are the env's. The view pickles (``gymnasium.utils.EzPickle``)
with the env it wraps.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import ParallelEnv

from marl_attn.env.fusion import N_ACL_ACTIONS, N_LDES, N_MOTOR
from marl_attn.env.spaces import AGENTS

ACL_ACTIONS = ("discrete", "box")
ACL_DIM = N_LDES * N_MOTOR + N_LDES + N_ACL_ACTIONS  # 35 + 7 + 12 = 54
DECISION = spaces.Box(0.0, 1.0, (N_MOTOR + 1,), np.float32)


def flat_acl_observation(obs: dict) -> np.ndarray:
    """The ACL's Dict observation as its (54,) float32 vector."""
    return np.concatenate(
        (obs["observation"].reshape(-1), obs["attended"], obs["action_mask"]),
        dtype=np.float32, casting="unsafe",
    )  # fmt: skip


class FlatView(ParallelEnv, EzPickle):
    """A parallel env with Box / Discrete spaces only (see the module docstring).

    Args:
        env: ``marl_attn.parallel_env(...)`` (or another env of the same spaces).
        acl_action: ``"discrete"`` (the ACL's ``Discrete(12)``, its mask in its info) or
            ``"box"`` (12 scores in [0, 1]; the allowed action of the highest score runs).
    """

    def __init__(self, env, acl_action: str = "discrete"):
        EzPickle.__init__(self, env, acl_action)
        if acl_action not in ACL_ACTIONS:
            raise ValueError(f"acl_action must be one of {ACL_ACTIONS}, got {acl_action!r}")
        self.env, self.acl_action = env, acl_action
        self.metadata = env.metadata
        self.render_mode = env.render_mode
        acl_act = (
            spaces.Discrete(N_ACL_ACTIONS)
            if acl_action == "discrete"
            else spaces.Box(0.0, 1.0, (N_ACL_ACTIONS,), np.float32)
        )
        self._obs = {}
        self._act = {}
        for agent in AGENTS:
            if agent == "acl":
                self._obs[agent] = spaces.Box(0.0, 1.0, (ACL_DIM,), np.float32)
                self._act[agent] = acl_act
            else:
                self._obs[agent] = env.observation_space(agent)
                self._act[agent] = DECISION
        self._mask: np.ndarray | None = None

    def __getattr__(self, name: str):
        # the env's other attributes (scenario, phase, world ...), as PettingZoo's wrappers do
        if name.startswith("_") or name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    # -- PettingZoo's attributes, the env's ------------------------------------------------
    @property
    def possible_agents(self):
        return self.env.possible_agents

    @property
    def agents(self):
        return self.env.agents

    @property
    def state_space(self):
        return self.env.state_space

    @property
    def unwrapped(self):
        return self.env.unwrapped

    def observation_space(self, agent: str):
        return self._obs[agent]

    def action_space(self, agent: str):
        return self._act[agent]

    # -- the API ---------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._flat(obs, infos)

    def step(self, actions: dict):
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent id, got {type(actions)}")
        out = {}
        for agent, act in actions.items():
            if agent == "acl":
                out[agent] = self._acl(act)
            elif agent in self._act and not isinstance(act, dict):  # a dict: the env's form
                a = np.asarray(act)
                if a.shape != DECISION.shape:
                    raise ValueError(
                        f"{agent}: action must be {DECISION} (5 belief values, then the "
                        f"expertness), got shape {a.shape}"
                    )
                out[agent] = {"belief": a[:N_MOTOR], "expertness": a[N_MOTOR:]}
            else:
                out[agent] = act  # the env says what is wrong with it
        obs, rewards, terms, truncs, infos = self.env.step(out)
        obs, infos = self._flat(obs, infos)
        return obs, rewards, terms, truncs, infos

    def _acl(self, act):
        if self.acl_action == "discrete":
            return act
        scores = np.asarray(act, dtype=np.float64).reshape(-1)
        if scores.shape != (N_ACL_ACTIONS,) or not np.isfinite(scores).all():
            raise ValueError(f"acl: action must be 12 finite scores, got {act!r}")
        return int(np.argmax(np.where(self._mask > 0, scores, -np.inf)))

    def _flat(self, obs: dict, infos: dict) -> tuple[dict, dict]:
        if "acl" in obs:
            acl = obs["acl"]
            self._mask = acl["action_mask"]
            obs = {**obs, "acl": flat_acl_observation(acl)}
            if self.acl_action == "discrete" and "acl" in infos:
                infos = {**infos, "acl": {**infos["acl"], "action_mask": self._mask.copy()}}
        return obs, infos

    def state(self):
        return self.env.state()

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()
