"""The Gymnasium single-agent view (marl_attn.wrappers): the API, seeding, the ACL's mask."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pinned import GIST_KW, START_KW

import marl_attn
from marl_attn.agents.factory import default_agents
from marl_attn.env.task import LDES
from marl_attn.training.episodes import run_episode
from marl_attn.wrappers import ModelAgent, SingleAgentEnv, allowed_acl_action

STEPS = 20  # motor steps an episode at most: short episodes keep the tests fast


def view(agent="acl", phase=3, **kw) -> SingleAgentEnv:
    env = marl_attn.parallel_env(
        "paper", phase=phase, episode__max_motor_steps=STEPS, **START_KW, **GIST_KW
    )
    return SingleAgentEnv(env, agent, **kw)


def checked(env) -> list[str]:
    """check_env's warnings (it raises on a failure)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    return [str(w.message) for w in caught]


def test_check_env_passes_for_the_acl_view():
    env = view()
    assert checked(env) == []
    assert env.action_space.n == 12
    assert set(env.observation_space.spaces) == {"observation", "attended", "action_mask"}
    env.close()


@pytest.mark.parametrize("agent, phase", [("lde_ir", 1), ("full_observer", 2), ("lde_mn", 3)])
def test_check_env_passes_for_an_lde_and_the_full_observer(agent, phase):
    env = view(agent, phase)
    # Only the env's own unbounded expertness space draws warnings (Box up to infinity).
    assert all("Box action space" in w for w in checked(env)), checked(env)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    assert "action_mask" not in info
    env.close()


def _trajectory(env, seed: int, steps: int = 30) -> list:
    """Observations, rewards and ends of ``steps`` steps of a fixed random action sequence."""
    env.action_space.seed(7)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        out.append((obs, r, term, trunc))
        if term or trunc:
            obs, _ = env.reset(seed=seed + 1)
    return out


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(np.array_equal(a, b))


@pytest.mark.parametrize("agent, phase", [("acl", 3), ("lde_ir", 1)])
def test_reset_with_a_seed_gives_the_same_trajectory(agent, phase):
    env = view(agent, phase)
    first = _trajectory(env, seed=5)
    assert len(first) == 31
    assert _same(first, _trajectory(env, seed=5))
    if agent == "lde_ir":  # the IR noise follows the seed (the untrained LDEs' beliefs
        # that the ACL sees are uniform whatever the seed)
        assert not _same(first, _trajectory(env, seed=11))
    env.close()


def test_a_bad_agent_id_or_policy_says_what_is_wrong_in_one_line():
    cases = [
        (dict(agent="pilot"), ValueError, "agent 'pilot' is not an agent (phase 3); live agents"),
        (dict(agent="acl", phase=1), ValueError, "agent 'acl' is not live in this env (phase 1)"),
        (dict(policies={"lde_mn": 3}), TypeError, "policy for 'lde_mn' must have act("),
        (dict(policies={"acl": print}), ValueError, "'acl' is the agent this env is for"),
        (dict(policies={"pilot": print}), ValueError, "'pilot' is not an agent"),
        (dict(invalid_action="ignore"), ValueError, "invalid_action must be one of"),
    ]
    for kw, error, text in cases:
        with pytest.raises(error) as err:
            view(**kw)
        assert text in str(err.value) and "\n" not in str(err.value)


def test_a_masked_action_runs_as_the_product_of_the_consulted_beliefs():
    env = view(invalid_penalty=-3.0)
    obs, info = env.reset(seed=2)
    assert info["forced_steps"] == 1  # the gist was taken by the wrapper
    assert obs["attended"].tolist() == [1, 0, 0, 0, 0, 0, 0]
    assert not info["action_mask"][0] and info["action_mask"][1:].all()
    expected = 7 + int(np.argmax(obs["observation"][0]))  # the gist's preferred motor action
    assert allowed_acl_action(0, obs) == expected
    obs, reward, term, trunc, info = env.step(0)  # look at the gist again: masked
    assert info["invalid_action"] and info["executed_action"] == expected
    assert info["motor_step"] and info["motor_action"] == expected - 7
    # the motor reward, the penalty, the gist at the reset (-1.5, carried to the first step)
    # and the next decision's gist (taken by the wrapper)
    assert info["forced_steps"] == (0 if term or trunc else 1)
    gist = -1.5 if info["forced_steps"] else 0.0
    assert reward == pytest.approx(info["motor_reward"] - 3.0 - 1.5 + gist)
    obs, reward, term, trunc, info = env.step(6)  # IR: allowed
    assert not info["invalid_action"] and info["executed_action"] == 6
    assert reward == pytest.approx(-0.5) and info["forced_steps"] == 0
    assert obs["attended"].tolist() == [1, 0, 0, 0, 0, 0, 1]
    assert env.action_masks().tolist() == [0, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1]
    for bad in (12, -1, 2.5, "3"):  # outside the action space: an error, not a remap
        with pytest.raises(ValueError, match=r"acl: action .* is not in Discrete\(12\)"):
            env.step(bad)
    env.close()


def test_without_skipping_the_learner_sees_the_gist_steps_and_raise_passes_masked_actions():
    env = view(skip_forced=False, invalid_action="raise")
    obs, info = env.reset(seed=2)
    assert obs["action_mask"].tolist() == [1] + [0] * 11 and info["forced_steps"] == 0
    obs, reward, *_ = env.step(0)
    assert reward == pytest.approx(-1.5) and obs["attended"][0] == 1
    with pytest.raises(ValueError, match=r"acl: action 0 \(consult lde_mn\) is masked"):
        env.step(0)
    env.close()
    with pytest.raises(AttributeError, match="only the acl has one"):
        view("lde_ir", 1).action_masks()


class Counting:
    """An LDE policy that counts its calls."""

    def __init__(self):
        self.acts = self.learns = 0

    def act(self, observation, info=None):
        self.acts += 1
        return {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}

    def learn(self, *args):
        self.learns += 1


def test_the_others_act_every_env_step_and_learn_only_when_asked():
    frozen, learning = Counting(), Counting()
    for policy, learn in ((frozen, False), (learning, True)):
        env = view(policies={"lde_ir": policy, "lde_rf": lambda obs, info, p=policy: p.act(obs)},
                   learn_others=learn)  # fmt: skip
        env.reset(seed=1)
        for _ in range(4):
            env.step(11)  # slow, right after the gist
        env.close()
    # 1 gist at reset + 4 x (motor step + next gist) = 9 env steps, two ids calling act
    assert frozen.acts == learning.acts == 18
    assert frozen.learns == 0 and learning.learns == 9


def test_a_stable_baselines3_model_learns_in_the_view_and_plays_in_the_env(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    env = view()
    model = sb3.PPO("MultiInputPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0,
                    device="cpu")  # fmt: skip
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64
    acl = ModelAgent(model)
    path = acl.save(tmp_path / "acl.zip")
    again = ModelAgent(model).load(path)
    obs, _ = env.reset(seed=3)
    assert again.act(obs) == acl.act(obs)
    agents = {**default_agents(env.env.scenario, agents=LDES), "acl": acl}
    stats = run_episode(env.env, agents, seed=4, learn=False)
    assert 0 < stats.motor_steps <= STEPS
    assert stats.consultations >= stats.motor_steps  # the gist, every decision
    env.close()
