"""The env with the MARL libraries people reach for, trained briefly (the examples of
docs/tutorials/plug-in.md):

- RLlib's PPO through RLlib's own ``ParallelPettingZooEnv``, one policy per agent, trains one
  iteration in phase 1 (the LDEs and the full observer: the env's Dict actions as they are)
  and one in phase 3 (the LDEs and the ACL, through ``FlatView``: RLlib's default model
  takes no Dict observation). RLlib's defaults hold for everything the env sees: the
  model, the action distributions, the normalisation and clipping of continuous actions,
  the sampling of the ACL's Discrete(12) without its mask. Only the sizes are cut for
  the tests' time: a 256-step batch, one epoch, sampling in the driver (no env runners).
- SuperSuit's vector env (``pad_observations_v0``, ``pad_action_space_v0``, ``flatten_v0``,
  ``pettingzoo_env_to_vec_env_v1``, ``concat_vec_envs_v1``) with Stable-Baselines3's PPO
  trains the LDEs and the full observer of phase 1 as one shared policy, 4096 agent steps,
  and the LDEs and the ACL of phase 3 (its action as 12 scores), 2048.

Each needs its extra; without it the test is skipped (with ``CI`` set, it fails).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import marl_attn
from marl_attn.env.task import LDES
from marl_attn.wrappers import FlatView

BATCH = 256


def need(module: str):
    try:
        return pytest.importorskip(module)
    except pytest.skip.Exception:
        if os.environ.get("CI"):
            pytest.fail(f"{module} is missing: pip install '.[test]'")
        raise


@pytest.fixture(scope="module")
def ray_session():
    ray = need("ray")
    need("ray.rllib")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray
    ray.shutdown()


def road(phase: int):
    """The env RLlib builds: the raw env in phase 1, the flat view in phase 3."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = marl_attn.parallel_env("paper", phase=phase)
    return ParallelPettingZooEnv(FlatView(env) if phase == 3 else env)


@pytest.mark.parametrize("phase", [1, 3])
def test_rllib_ppo_trains_one_iteration_one_policy_per_agent(ray_session, phase):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    name = f"marl_attn_road_phase{phase}"
    register_env(name, lambda config: road(phase))
    agents = [*LDES, "full_observer" if phase == 1 else "acl"]
    config = (
        PPOConfig()
        .environment(name)
        .multi_agent(policies=set(agents), policy_mapping_fn=lambda agent, *a, **k: agent)
        .env_runners(num_env_runners=0)
        .training(train_batch_size_per_learner=BATCH, num_epochs=1)
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        result = algo.train()
    finally:
        algo.stop()
    runners = result["env_runners"]
    assert runners["num_env_steps_sampled_lifetime"] >= BATCH, f"{runners}"
    assert runners["num_episodes_lifetime"] >= 1, "no episode ended in the iteration"
    learned = result["learners"]
    for agent in agents:
        loss = float(learned[agent]["total_loss"])
        assert math.isfinite(loss), f"{agent}: total loss {loss}"
        assert runners["num_agent_steps_sampled_lifetime"][agent] >= BATCH, f"{agent}"


@pytest.mark.parametrize(("phase", "steps"), [(1, 4096), (3, 2048)])
def test_supersuit_vector_env_trains_with_sb3_ppo(phase, steps):
    ss = need("supersuit")
    sb3 = need("stable_baselines3")
    torch = need("torch")
    from stable_baselines3.common.utils import set_random_seed

    torch.set_num_threads(1)
    # phase 3: the ACL's action as 12 scores, so that every agent's action is a Box to pad
    env = FlatView(marl_attn.parallel_env("paper", phase=phase), acl_action="box")
    env = ss.flatten_v0(ss.pad_action_space_v0(ss.pad_observations_v0(env)))
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    dims = (32, 6) if phase == 1 else (54, 12)
    assert vec.num_envs == 8 and vec.observation_space.shape == (dims[0],)
    assert vec.action_space.shape == (dims[1],)
    set_random_seed(0)  # SuperSuit's vector env has no seed(): PPO(seed=...) would call it
    model = sb3.PPO("MlpPolicy", vec, n_steps=128, batch_size=256, n_epochs=2, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=steps)
    assert model.num_timesteps == steps, f"{model.num_timesteps} steps"
    moved = sum(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(),
                                                      strict=True))  # fmt: skip
    assert moved > 0, "PPO's update changed no parameter"
    obs = vec.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, dims[1]) and np.all((action >= 0.0) & (action <= 1.0))
    vec.close()
