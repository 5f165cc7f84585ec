"""The views of marl_attn.wrappers: the Gymnasium single-agent view (the API, seeding, the
ACL's mask) and the flat view (plain spaces, the same drive as the env, PettingZoo's checks,
SuperSuit's wrappers on every phase)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.spaces import Box, Discrete
from gymnasium.utils.env_checker import check_env
from pinned import GIST_KW, START_KW

import marl_attn
from marl_attn.agents.factory import default_agents
from marl_attn.env.task import LDES
from marl_attn.training.episodes import run_episode
from marl_attn.wrappers import FlatView, ModelAgent, SingleAgentEnv, allowed_acl_action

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
    assert checked(env) == [], "every Box is finite: no warning"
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
        with pytest.raises(ValueError, match=r"acl: action .* Discrete\(12\)"):
            env.step(bad)
    env.close()


def test_without_skipping_the_learner_sees_the_gist_steps_and_raise_passes_masked_actions():
    env = view(skip_forced=False, invalid_action="raise")
    env.env.invalid_action = "raise"  # the env's own policy decides: here, strict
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


# -- the flat view -----------------------------------------------------------------------------
def flat_pair(phase, **kw):
    """(the env, its flat view over a second env of the same settings)."""
    make = lambda: marl_attn.parallel_env(  # noqa: E731
        "paper", phase=phase, episode__max_motor_steps=STEPS, **START_KW, **GIST_KW
    )
    return make(), FlatView(make(), **kw)


@pytest.mark.parametrize("phase", [1, 2, 3])
def test_flat_view_spaces_are_boxes_and_discrete(phase):
    env, flat = flat_pair(phase)
    for agent in flat.possible_agents:
        obs, act = flat.observation_space(agent), flat.action_space(agent)
        assert isinstance(obs, Box) and np.isfinite(obs.low).all() and np.isfinite(obs.high).all()
        assert isinstance(act, Discrete if agent == "acl" else Box), f"{agent}: {act}"
        assert flat.observation_space(agent) is obs and flat.action_space(agent) is act
    if phase == 3:
        assert flat.observation_space("acl").shape == (54,)
        assert flat.action_space("acl").n == 12
    assert flat.action_space("lde_mn").shape == (6,)
    assert flat.state_space is env.state_space or flat.state_space == env.state_space
    env.close()
    flat.close()


def test_flat_view_drives_as_the_env_does_and_shows_the_mask_in_the_acls_info():
    env, flat = flat_pair(3)
    obs, infos = env.reset(seed=4)
    fobs, finfos = flat.reset(seed=4)
    assert finfos["acl"]["action_mask"].tolist() == [1] + [0] * 11
    assert "action_mask" not in finfos["lde_mn"] and "action_mask" not in infos["acl"]
    rng = np.random.default_rng(0)
    for k in range(30):
        b = rng.random((len(LDES), 5)).astype(np.float32)
        e = rng.random((len(LDES), 1)).astype(np.float32)
        acl = [0, 6, 9][k % 3]
        acts = {a: {"belief": b[i], "expertness": e[i]} for i, a in enumerate(LDES)}
        facts = {a: np.concatenate([b[i], e[i]]) for i, a in enumerate(LDES)}
        obs, rew, term, trunc, infos = env.step({**acts, "acl": acl})
        fobs, frew, fterm, ftrunc, finfos = flat.step({**facts, "acl": acl})
        assert rew == frew and term == fterm and trunc == ftrunc, f"step {k}"
        for a in LDES:
            assert np.array_equal(obs[a], fobs[a]), f"step {k}: {a}'s observation"
        want = np.concatenate([obs["acl"]["observation"].reshape(-1), obs["acl"]["attended"],
                               obs["acl"]["action_mask"]]).astype(np.float32)  # fmt: skip
        assert fobs["acl"].dtype == np.float32 and np.array_equal(fobs["acl"], want), f"step {k}"
        assert np.array_equal(finfos["acl"]["action_mask"], obs["acl"]["action_mask"])
        assert infos["acl"]["truth"] == finfos["acl"]["truth"], f"step {k}: the drives differ"
    with pytest.raises(ValueError, match=r"^lde_mn: action must be Box\(0.0, 1.0, \(6,\)"):
        flat.step({**facts, "lde_mn": np.zeros(5), "acl": 0})
    env.close()
    flat.close()


def test_flat_view_box_scores_pick_the_best_allowed_action():
    _, flat = flat_pair(3, acl_action="box")
    flat.reset(seed=0)
    lde = {a: np.full(6, 0.5, np.float32) for a in LDES}
    scores = np.linspace(0.0, 1.0, 12, dtype=np.float32)  # 11 (motor slow) is the best
    info = flat.step({**lde, "acl": scores})[4]["acl"]
    assert info["acl_action"] == 0 and info["invalid_actions"] == 0, "the gist, only allowed"
    info = flat.step({**lde, "acl": scores})[4]["acl"]
    assert (info["acl_action"], info["motor_action_name"]) == (11, "slow"), f"{info}"
    assert "action_mask" not in info, "a Box action has no mask to sample with"
    with pytest.raises(ValueError, match="acl_action must be one of"):
        FlatView(flat.env, acl_action="scores")
    flat.close()


@pytest.mark.parametrize("acl_action", ["discrete", "box"])
@pytest.mark.parametrize("phase", [1, 2, 3])
def test_flat_view_passes_parallel_api_test(phase, acl_action):
    from pettingzoo.test import parallel_api_test

    _, flat = flat_pair(phase, acl_action=acl_action)
    parallel_api_test(flat, num_cycles=100)
    flat.close()


@pytest.mark.parametrize("phase", [1, 2, 3])
def test_supersuit_pads_flattens_and_vectorises_every_phase(phase):
    ss = pytest.importorskip("supersuit")
    _, flat = flat_pair(phase, acl_action="box")
    env = ss.flatten_v0(ss.pad_action_space_v0(ss.pad_observations_v0(flat)))
    dim = 54 if phase == 3 else 32
    for agent in env.possible_agents:
        assert env.observation_space(agent).shape == (dim,), f"{agent}"
        assert env.action_space(agent).shape == ((12,) if phase == 3 else (6,)), f"{agent}"
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0,
                                base_class="stable_baselines3")  # fmt: skip
    obs = vec.reset()
    assert obs.shape == (8, dim) and vec.num_envs == 8
    space = vec.action_space
    space.seed(0)
    for _ in range(5):
        obs, rewards, dones, infos = vec.step(np.stack([space.sample() for _ in range(8)]))
        assert obs.shape == (8, dim) and rewards.shape == (8,) and len(infos) == 8
    vec.close()


def test_a_library_lde_trains_in_the_flat_single_agent_view_and_plays_in_the_env():
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    _, flat = flat_pair(2)
    env = SingleAgentEnv(flat, "lde_ir")  # the others: Bayesian, in the env's action form
    assert checked(env) == []
    assert env.action_space.shape == (6,) and env.observation_space.shape == (8,)
    model = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0,
                    device="cpu")  # fmt: skip
    model.learn(total_timesteps=64)
    ir = ModelAgent(model, agent="lde_ir", flat=True)
    raw = flat.env
    obs, _ = raw.reset(seed=1)
    act = ir.act(obs["lde_ir"])
    assert set(act) == {"belief", "expertness"} and act["belief"].shape == (5,)
    agents = {**default_agents(raw.scenario, agents=[a for a in LDES if a != "lde_ir"]),
              **default_agents(raw.scenario, agents=["full_observer"]), "lde_ir": ir}  # fmt: skip
    stats = run_episode(raw, agents, seed=2, learn=False, phase=2)
    assert 0 < stats.motor_steps <= STEPS
    env.close()
