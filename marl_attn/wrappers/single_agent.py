"""One agent of the parallel env as a Gymnasium env, for single-agent libraries.

``SingleAgentEnv`` shows one agent id of a PettingZoo ``ParallelEnv``
(``marl_attn.parallel_env(...)``) as a ``gymnasium.Env``: the agent's observation and action
spaces, its reward, the env's termination and truncation, and the env's info. The other live
agents are played by given policies; every env step, each is asked for its action first.

- **Policies of the others** (``policies``): {agent id: policy}, a policy being an object of
  the agent protocol (``marl_attn.agents.protocol``; its ``act(observation, info)`` is
  called, ``info`` being its info of the previous step, None after a reset) or a callable
  ``f(observation, info) -> action``. A live agent without one gets the project's Bayesian
  agent (``marl_attn.agents.factory.default_agents`` for the env's scenario, seeded
  ``seed``), untrained: pass trained ones (a ``Runner``'s ``agents``) for an ACL worth
  training. With ``learn_others=True`` their ``learn`` is called after every step (as the
  training runner does; a plain callable learns nothing); by default they are frozen, so the
  view is a stationary env.
- **The ACL's action mask.** The mask is in the observation (``action_mask``), in the info
  (``info["action_mask"]``) and from ``SingleAgentEnv.action_masks`` (the method
  sb3-contrib's ``MaskablePPO`` calls). A masked action is not an error: it is replaced by
  the allowed action it stands for (``allowed_acl_action``, the env's own remap rule): at
  the start of a decision the gist's consultation (the only allowed action), else (a second
  look at an LDE already consulted in this decision: it tells nothing new) the motor action
  that the product of the consulted beliefs prefers. The step's reward is then the env's
  plus ``invalid_penalty`` (default 0) and its info says ``invalid_action: True`` and the
  ``executed_action``. With ``invalid_action="raise"`` a masked action goes to the env as
  it is, under the env's own policy (an env made with ``invalid_action="raise"`` raises its
  ValueError; the default env remaps it and counts it in infos' ``invalid_actions``).
- **Forced steps** (``skip_forced=True``, the default): a step where the ACL's mask allows
  one action only (the gist's consultation that starts every decision) is taken by the
  wrapper, and its reward is added to the reward of the step that returned to the learner
  (at a reset: to the first step's). So every step the learner sees is a choice; with
  ``skip_forced=False`` it sees them all.
- **Seeding.** ``reset(seed=s)`` resets the env with ``s``; with frozen, deterministic
  policies of the others, the same seed and actions give the same trajectory.

The wrapper knows PettingZoo and Gymnasium only: no single-agent library, no simulator.
``ModelAgent`` goes the other way: a trained single-agent model (anything with
``predict(observation, deterministic=...)``, as Stable-Baselines3's) as an agent of the
protocol, so the project's evaluation and training runner can play it.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from marl_attn.env.actions import INVALID_ACTIONS, acl_action_index, remap_acl_action
from marl_attn.env.fusion import N_MOTOR
from marl_attn.env.spaces import AGENTS
from marl_attn.wrappers.flat import flat_acl_observation


def allowed_acl_action(action, observation) -> int:
    """The allowed ACL action that ``action`` stands for, given the ACL's ``observation``.

    An allowed action is itself. A masked one: when no motor action is allowed (a decision's
    forced first look, the gist), the first allowed action; else the motor action (7-11)
    preferred by the product of the beliefs consulted so far (uniform when none): the env's
    own remap (``marl_attn.env.actions.remap_acl_action``). An action outside
    ``Discrete(12)`` is a ValueError.
    """
    a = acl_action_index(action)
    return remap_acl_action(
        a, np.asarray(observation["action_mask"]), observation["attended"],
        observation["observation"],
    )  # fmt: skip


def _as_policy(agent: str, policy):
    """``policy``'s act function, or a one-line error."""
    act = getattr(policy, "act", None)
    if callable(act):
        return act
    if callable(policy):
        return policy
    raise TypeError(
        f"policy for {agent!r} must have act(observation, info) or be a callable "
        f"f(observation, info) -> action, got {type(policy).__name__}"
    )


class SingleAgentEnv(gym.Env):
    """One agent of a parallel env as a Gymnasium env (see the module docstring).

    Args:
        env: a PettingZoo ParallelEnv (``marl_attn.parallel_env(...)``) in which ``agent`` is
            live (the ACL: phase 3; an LDE: any phase; the full observer: phases 1, 2).
        agent: the agent id the learner plays.
        policies: {agent id: policy or callable} for the other agents; missing ones get the
            Bayesian defaults of the env's scenario.
        learn_others: call the others' ``learn`` after every step.
        invalid_action: ``"remap"`` (a masked ACL action becomes the allowed one it stands
            for) or ``"raise"`` (it goes to the env as it is, under the env's policy).
        invalid_penalty: added to the reward of a step whose action was remapped.
        skip_forced: the wrapper takes the steps where the ACL has one allowed action.
        seed: the seed of the default policies.
    """

    def __init__(
        self,
        env: ParallelEnv,
        agent: str,
        policies: dict | None = None,
        learn_others: bool = False,
        invalid_action: str = "remap",
        invalid_penalty: float = 0.0,
        skip_forced: bool = True,
        seed: int = 0,
    ):
        live = list(getattr(env, "possible_agents", []))
        if agent not in live:
            why = "is not live in this env" if agent in AGENTS else "is not an agent"
            phase = getattr(env, "phase", None)
            where = f" (phase {phase})" if phase is not None else ""
            raise ValueError(f"agent {agent!r} {why}{where}; live agents: {', '.join(live)}")
        if invalid_action not in INVALID_ACTIONS:
            raise ValueError(
                f"invalid_action must be one of {INVALID_ACTIONS}, got {invalid_action!r}"
            )
        self.env, self.agent = env, agent
        self.observation_space = env.observation_space(agent)
        self.action_space = env.action_space(agent)
        self.render_mode = getattr(env, "render_mode", None)
        self.metadata = {
            "render_modes": list(env.metadata.get("render_modes", [])),
            "render_fps": env.metadata.get("render_fps", 5),
        }
        self.learn_others = learn_others
        self.invalid_action, self.invalid_penalty = invalid_action, float(invalid_penalty)
        self.skip_forced = skip_forced
        self._seed = seed
        self.policies: dict = {}
        for other, policy in dict(policies or {}).items():
            if other == agent:
                raise ValueError(f"policies: {agent!r} is the agent this env is for")
            if other not in live and other not in AGENTS:
                raise ValueError(f"policies: {other!r} is not an agent; agents: {', '.join(live)}")
            _as_policy(other, policy)
            self.policies[other] = policy
        self._add_defaults(live)
        self._all_obs: dict | None = None
        self._prev: dict = {}
        self._pending = 0.0

    @property
    def _obs(self):
        return None if self._all_obs is None else self._all_obs[self.agent]

    # -- the others ----------------------------------------------------------------------
    def _add_defaults(self, live) -> None:
        missing = [a for a in live if a != self.agent and a not in self.policies]
        if not missing:
            return
        scenario = getattr(self.env, "scenario", None)
        if scenario is None:
            raise ValueError(f"policies: none given for {', '.join(missing)}")
        from marl_attn.agents.factory import default_agents

        self.policies.update(default_agents(scenario, seed=self._seed, agents=missing))

    # -- the Gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset the env (``seed``, ``options`` go to it); the learner's observation and info.

        The info is the env's, with ``forced_steps`` (steps the wrapper took: the first
        decision's gist) and, for the ACL, ``action_mask`` (booleans).
        """
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        if self.agent not in self.env.agents:
            raise ValueError(
                f"agent {self.agent!r} is not live after this reset; live agents: "
                f"{', '.join(self.env.agents)}"
            )
        self._add_defaults(self.env.agents)
        self._all_obs, self._prev = obs, {a: None for a in self.env.agents}
        info = dict(infos[self.agent])
        # A consultation never ends an episode: the forced ones leave it running.
        self._pending, _, _, info["forced_steps"] = self._skip_forced()
        return self._obs, self._with_mask(info)

    def step(self, action):
        """One step of the learner (and of every other live agent).

        Returns the Gymnasium 5-tuple. The info is the env's of the learner's own step, with
        ``invalid_action``, ``executed_action``, ``forced_steps`` (steps the wrapper took
        after it) and, for the ACL, ``action_mask`` (booleans) of the observation returned.
        """
        if self._all_obs is None:
            raise RuntimeError("step() before reset(): call reset() first")
        reward, terminated, truncated, info = self._env_step(action)
        reward += self._pending
        self._pending, info["forced_steps"] = 0.0, 0
        if not (terminated or truncated):
            more, terminated, truncated, info["forced_steps"] = self._skip_forced()
            reward += more
        return self._obs, float(reward), bool(terminated), bool(truncated), self._with_mask(info)

    def _env_step(self, action):
        """One env step with the learner's ``action``: (reward, terminated, truncated, info)."""
        executed, invalid = action, False
        if self.agent == "acl" and self.invalid_action == "remap":
            executed = allowed_acl_action(action, self._obs)
            invalid = executed != acl_action_index(action)
        obs = self._all_obs
        actions = {
            a: _as_policy(a, self.policies[a])(obs[a], self._prev.get(a))
            for a in self.env.agents
            if a != self.agent
        }
        actions[self.agent] = executed
        nobs, rewards, terms, truncs, infos = self.env.step(actions)
        if self.learn_others:
            for a, act in actions.items():
                learn = getattr(self.policies[a], "learn", None) if a != self.agent else None
                if callable(learn):  # a plain callable learns nothing
                    learn(obs[a], act, rewards[a], nobs[a], terms[a], truncs[a], infos[a])
        self._all_obs, self._prev = nobs, infos
        info = dict(infos[self.agent])
        info["invalid_action"], info["executed_action"] = invalid, executed
        reward = float(rewards[self.agent]) + (self.invalid_penalty if invalid else 0.0)
        return reward, terms[self.agent], truncs[self.agent], info

    def _skip_forced(self) -> tuple[float, bool, bool, int]:
        """Take the steps with one allowed action: (their reward, terminated, truncated, n)."""
        reward, n = 0.0, 0
        terminated = truncated = False
        while self.skip_forced and not (terminated or truncated):
            mask = self._mask()
            if mask is None or int(mask.sum()) != 1:
                break
            r, terminated, truncated, _ = self._env_step(int(np.flatnonzero(mask)[0]))
            reward, n = reward + r, n + 1
        return reward, terminated, truncated, n

    def _mask(self) -> np.ndarray | None:
        obs = self._obs
        if isinstance(obs, dict) and "action_mask" in obs:
            return np.asarray(obs["action_mask"])
        return None

    def _with_mask(self, info: dict) -> dict:
        mask = self._mask()
        if mask is not None:
            info["action_mask"] = mask.astype(bool)
        return info

    def action_masks(self) -> np.ndarray:
        """The allowed actions now, as booleans (the method sb3-contrib's MaskablePPO calls)."""
        mask = self._mask()
        if mask is None:
            raise AttributeError(f"{self.agent!r} has no action mask (only the acl has one)")
        return mask.astype(bool)

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


class ModelAgent:
    """A trained single-agent model as an agent of the protocol, for the project's evaluation.

    ``model`` is anything with ``predict(observation, deterministic=...) -> (action, state)``
    (a Stable-Baselines3 algorithm, say). For the ACL a masked action is replaced as
    ``SingleAgentEnv`` does (``allowed_acl_action``), so that the model plays in the
    parallel env as it was trained. With ``flat=True`` the model was trained on
    :class:`~marl_attn.wrappers.FlatView`'s spaces: the ACL's Dict observation is flattened
    for it, and an LDE's (6,) action becomes the env's ``{"belief", "expertness"}``.
    ``learn`` does nothing (the model learns through its library); ``save`` and ``load`` use
    the model's.
    """

    def __init__(self, model, agent: str = "acl", deterministic: bool = True,
                 flat: bool = False):  # fmt: skip
        if not callable(getattr(model, "predict", None)):
            raise TypeError(f"model must have predict(observation, deterministic), got "
                            f"{type(model).__name__}")  # fmt: skip
        self.model, self.agent, self.deterministic = model, agent, deterministic
        self.flat = flat

    def act(self, observation, info=None):
        seen = observation
        if self.flat and self.agent == "acl":
            seen = flat_acl_observation(observation)
        action, _ = self.model.predict(seen, deterministic=self.deterministic)
        if self.agent == "acl":
            return allowed_acl_action(action, observation)
        if self.flat:
            a = np.asarray(action, dtype=np.float32).reshape(-1)
            return {"belief": a[:N_MOTOR], "expertness": a[N_MOTOR : N_MOTOR + 1]}
        return action

    def learn(self, observation, action, reward, next_observation, terminated, truncated, info):
        return None

    def save(self, path) -> Path:
        self.model.save(path)
        return Path(path)

    def load(self, path) -> ModelAgent:
        self.model = type(self.model).load(path)
        return self
