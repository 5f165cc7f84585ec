"""Baseline policies that show what learned attention is worth (issue 5's comparison).

- :class:`RandomDriver`: a full observer that prefers a random motor action each step.
- :class:`FixedConsultations`: an ACL that consults a fixed, a-priori set of LDEs every
  decision (the gist first when there is one), then acts on the product of their beliefs.
- :class:`RandomConsultations`: an ACL that consults a random set of LDEs whose size averages
  a given count, then acts on the product of their beliefs.

Both take ``fusion``: a function of the consulted beliefs' rows to a fused belief (the ACL's
own, :meth:`marl_attn.agents.acl.ACLAgent.product`, so that a baseline differs from the ACL
in whom it consults only); by default their normalised product.

They follow the agent protocol; ``learn`` does nothing and ``save`` writes their settings.

Every baseline at its own best: a scenario's ``baselines`` section gives a comparison policy
its own recipe (:class:`marl_attn.scenario.recipe.BaselineRecipe`), and
:func:`train_baselines` trains it in a run of its own, ``RUN_DIR/baselines/POLICY/`` (its
metrics, checkpoint and scenario, resumable like any run): phase 1 and, when the recipe has
one (``phases.phase2_max_episodes`` above 0), phase 2. Without a phase 2 (with ``--quick``
too) the LDEs of that run are :class:`Inert`: in phase 1 the advisor drives and the full
observer learns nothing from the LDEs, so its lessons are the same, bit for bit, and the run
costs a fraction of a phase 1 with seven learners.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from marl_attn.env.fusion import N_LDES, N_MOTOR, product_of_beliefs
from marl_attn.env.task import LDES


class _Fixed:
    def learn(self, *args, **kwargs) -> None:
        return None

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps({"baseline": type(self).__name__}))
        return path

    def load(self, path):
        return self


class Inert(_Fixed):
    """An LDE that says nothing: a uniform belief, no expertness (a stand-in where no one
    reads its belief)."""

    def act(self, observation, info=None) -> dict:
        return {"belief": np.full(N_MOTOR, 1.0 / N_MOTOR, dtype=np.float32),
                "expertness": np.zeros(1, dtype=np.float32)}  # fmt: skip


class RandomDriver(_Fixed):
    """A belief that is one random motor action (with full expertness)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def act(self, observation, info=None) -> dict:
        b = np.zeros(N_MOTOR, dtype=np.float32)
        b[self.rng.integers(N_MOTOR)] = 1.0
        return {"belief": b, "expertness": np.ones(1, dtype=np.float32)}


plain_product = product_of_beliefs  # the default fusion: the normalised product, no prior


def _act_on_product(observation, fusion=plain_product) -> int:
    att = np.asarray(observation["attended"], dtype=bool)
    rows = np.asarray(observation["observation"])[att]
    return N_LDES + int(np.argmax(fusion(rows)))


class FixedConsultations(_Fixed):
    """Consult ``ldes`` (ids or indices) in order every decision, then act on their product."""

    def __init__(self, ldes=("lde_mn", "lde_mf", "lde_ir"), fusion=plain_product):
        self.order = [LDES.index(x) if isinstance(x, str) else int(x) for x in ldes]
        self.fusion = fusion

    def act(self, observation, info=None) -> int:
        mask = np.asarray(observation["action_mask"])
        if not mask[N_LDES:].any():
            return int(np.flatnonzero(mask)[0])  # the forced gist
        att = np.asarray(observation["attended"])
        for i in self.order:
            if not att[i] and mask[i]:
                return i
        return _act_on_product(observation, self.fusion)


class RandomConsultations(_Fixed):
    """Consult random LDEs, ``mean_count`` a decision on average (gist included)."""

    def __init__(self, mean_count: float, seed: int = 0, fusion=plain_product):
        self.mean_count = float(mean_count)
        self.fusion = fusion
        self.rng = np.random.default_rng(seed)
        self._target = None

    def act(self, observation, info=None) -> int:
        mask = np.asarray(observation["action_mask"])
        if not mask[N_LDES:].any():
            return int(np.flatnonzero(mask)[0])  # the forced gist
        done = int(np.asarray(observation["attended"]).sum())
        if self._target is None:  # a new decision: draw its number of consultations
            base = int(np.floor(self.mean_count))
            self._target = base + int(self.rng.random() < self.mean_count - base)
        free = np.flatnonzero(mask[:N_LDES])
        if done < self._target and len(free):
            return int(self.rng.choice(free))
        self._target = None
        return _act_on_product(observation, self.fusion)


BASELINES_DIR = "baselines"


def baseline_dir(run_dir, policy: str) -> Path:
    """Where ``policy``'s own run lives in the main run's directory."""
    return Path(run_dir) / BASELINES_DIR / policy


def _baseline_runner(scenario, policy: str, run_dir, seed: int, quick: bool, progress=None):
    from marl_attn.training.runner import Runner

    sc = scenario.baseline_scenario(policy)
    assert sc is not None, f"no baselines.{policy} recipe"
    agents = None
    if sc.phases.phase2_max_episodes == 0:  # phase 1 only (--quick too): the advisor drives
        from marl_attn.agents.factory import default_agents

        # seeded as in a run of all nine (each agent's seed is the run's + its index)
        full = default_agents(sc, seed=seed)
        agents = {**{a: Inert() for a in LDES}, "full_observer": full["full_observer"],
                  "acl": full["acl"]}  # fmt: skip
    return Runner(sc, baseline_dir(run_dir, policy), seed=seed, agents=agents, quick=quick,
                  progress=progress)  # fmt: skip


def train_baselines(scenario, run_dir, seed: int, quick: bool, progress=None) -> dict:
    """Train every policy of ``scenario.baselines`` in its own run (resumed from its
    checkpoint when there is one; a finished one is only loaded): ``{policy: {"agent",
    "recipe", "train_seconds", "run_dir"}}``. ``progress``: the runner's callback."""
    import time

    from marl_attn.training.runner import STATE

    out = {}
    for policy, recipe in scenario.baselines.items():
        runner = _baseline_runner(scenario, policy, run_dir, seed, quick, progress)
        resume = (runner.run_dir / "checkpoint" / STATE).exists()
        t0 = time.perf_counter()
        # to the end of phase 2, or of phase 1 when the recipe has no phase 2
        runner.run(resume=resume, pause_at=3 if runner.scenario.phases.phase2_max_episodes else 2)
        runner.env.close()
        out[policy] = {
            "agent": runner.agents[policy],
            "recipe": recipe.name,
            "train_seconds": round(time.perf_counter() - t0, 1),
            "run_dir": str(runner.run_dir),
        }
    return out


def checkpoint_agents(scenario, checkpoint, seed: int, ids=None) -> dict:
    """``{agent id: agent}`` loaded from a run's ``checkpoint/`` directory (``ids``: those
    agents; default all nine), without touching the run's other files."""
    from marl_attn.agents.factory import default_agents

    ck = Path(checkpoint)
    agents = default_agents(scenario, seed=seed, agents=ids)
    for agent, policy in list(agents.items()):
        loaded = policy.load(ck / f"{agent}.npz")
        if loaded is not None and loaded is not policy:
            agents[agent] = loaded
    return agents


def load_baselines(scenario, run_dir, seed: int) -> dict:
    """``{policy: agent}`` of the trained baselines of a run (from their checkpoints; a
    recipe whose run has no checkpoint is left out)."""
    from marl_attn.training.runner import STATE

    out = {}
    for policy in scenario.baselines:
        ck = baseline_dir(run_dir, policy) / "checkpoint"
        if (ck / STATE).exists():
            sc = scenario.baseline_scenario(policy)
            out[policy] = checkpoint_agents(sc, ck, seed, ids=[policy])[policy]
    return out
