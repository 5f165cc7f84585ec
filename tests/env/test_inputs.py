"""What the env does with every input a trainer or a user can get wrong, in numbers: the
invalid-action policy (remap and raise), strings and bools where numbers are due, ACL
actions that are not integers, reset seeds, a reset in the middle of an episode, a step
after close; infos with one type per key; the state and its space; the invalid-action
count in the run's episode statistics.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinned import GIST_KW, START_KW

import marl_attn
from marl_attn.env.actions import _in_bounds_normalised
from marl_attn.env.infos import INFO_TYPES, advisor_label
from marl_attn.env.task import LDES
from marl_attn.training.episodes import EpisodeStats, run_episode, summarise

FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
MOTOR = 7
IR = LDES.index("lde_ir")


def decision(pref: int | None = FAST, expertness=0.5, belief=None) -> dict:
    if belief is None:
        belief = np.full(5, 0.05, np.float32)
        belief[pref] = 0.8
    return {"belief": belief, "expertness": np.array([expertness], np.float32)}


def acts(env, acl=None, **per_agent) -> dict:
    out = {a: per_agent.get(a, decision()) for a in env.agents if a != "acl"}
    if "acl" in env.agents:
        out["acl"] = acl
    return out


def make(phase, **kw):
    env = marl_attn.parallel_env("paper", phase=phase, **START_KW, **GIST_KW, **kw)
    env.reset(seed=0)
    return env


# -- the invalid-action policy: remap ------------------------------------------------------
def test_masked_gist_becomes_the_gist():
    env = make(3)
    steps = env.world.truth.steps
    _, rewards, _, _, infos = env.step(acts(env, MOTOR + FAST))
    info = infos["acl"]
    assert (info["acl_action"], info["motor_step"]) == (0, False), f"{info['acl_action']}"
    assert (info["invalid_actions"], info["invalid_agents"]) == (1, ["acl"])
    assert rewards["acl"] == -1.5 and info["consulted"] == ["lde_mn"], f"{rewards}"
    assert env.world.truth.steps == steps, "the remapped gist moved the world"
    env.close()


def test_second_look_becomes_the_motor_action_of_the_consulted_product():
    env = make(3)
    mn = decision(belief=np.array([0.1, 0.6, 0.1, 0.1, 0.1], np.float32))
    env.step(acts(env, 0, lde_mn=mn))  # the gist
    steps = env.world.truth.steps
    _, rewards, _, _, infos = env.step(acts(env, 0))  # MN again: masked
    info = infos["acl"]
    assert info["motor_step"] and info["motor_action"] == LEFT, f"{info['motor_action']}"
    assert (info["acl_action"], info["chosen_by"]) == (MOTOR + LEFT, "acl"), f"{info}"
    assert info["invalid_agents"] == ["acl"] and rewards["acl"] == info["motor_reward"]
    assert env.world.truth.steps == steps + 1, "the remapped motor action did not move"
    env.close()


def test_out_of_box_decisions_are_clipped_and_counted():
    env = make(2, fusion="max_expertness")
    wild = {"lde_ln": decision(LEFT, expertness=7.0),
            "lde_rf": decision(belief=np.array([1.5, -0.5, 0.0, 0.0, 0.0], np.float32)),
            "lde_mn": decision(SLOW, expertness=-2.0)}  # fmt: skip
    _, _, _, _, infos = env.step(acts(env, **wild))
    info = infos["lde_mn"]
    assert info["invalid_agents"] == ["lde_mn", "lde_ln", "lde_rf"], info["invalid_agents"]
    assert info["invalid_actions"] == 3
    # 7.0 became 1.0 and beats the others' 0.5; the clipped RF belief is [1, 0, 0, 0, 0]
    assert (info["chosen_by"], info["motor_action"]) == ("lde_ln", LEFT), f"{info}"
    np.testing.assert_array_equal(info["lde_beliefs"][5], [1, 0, 0, 0, 0])
    env.close()


def test_valid_actions_count_nothing():
    env = make(3)
    for a in (0, IR, MOTOR + FAST):
        info = env.step(acts(env, a))[4]["acl"]
        assert (info["invalid_actions"], info["invalid_agents"]) == (0, []), f"step {a}"
    env.close()


# -- raise ---------------------------------------------------------------------------------
def test_raise_mode_keeps_the_strict_errors():
    env = make(3, invalid_action="raise")
    with pytest.raises(ValueError, match=r"^acl: action 7 \(motor fast\) is masked: each "
                                         r"decision starts with the gist; allowed: \[0\]$"):
        env.step(acts(env, MOTOR + FAST))
    with pytest.raises(ValueError, match=r"^lde_ln: expertness 7.0 is outside Box\(0.0, 1.0"):
        env.step(acts(env, 0, lde_ln=decision(expertness=7.0)))
    assert env.consultations.count == 0 and env.world.truth.steps == 0, "a rejected step acted"
    env.close()
    with pytest.raises(ValueError, match=r"invalid_action must be one of \('remap', 'raise'\)"):
        marl_attn.parallel_env("paper", invalid_action="ignore")


# -- malformed: an error in both modes ---------------------------------------------------------
@pytest.mark.parametrize("mode", ["remap", "raise"])
@pytest.mark.parametrize(
    ("action", "match"),
    [
        ({"belief": ["0.2"] * 5, "expertness": [0.5]}, r"^lde_rn: belief .* holds str"),
        ({"belief": [True, False, False, False, False], "expertness": [0.5]},
         r"^lde_rn: belief .* holds bools"),
        ({"belief": [0.2] * 5, "expertness": "0.5"}, r"^lde_rn: expertness '0.5' holds str"),
        ({"belief": [0.2] * 5, "expertness": True}, r"^lde_rn: expertness True holds bools"),
        ({"belief": [0.2] * 5, "expertness": [math.inf]}, r"^lde_rn: expertness must be one"),
        ({"belief": [math.nan] + [0.2] * 4, "expertness": [0.5]}, r"^lde_rn: belief has NaN"),
        ({"belief": [0.2] * 4, "expertness": [0.5]}, r"^lde_rn: belief must have 5 values"),
    ],
    ids=["str-belief", "bool-belief", "str-expertness", "bool-expertness", "inf", "nan", "4"],
)
def test_malformed_decisions_are_errors_in_both_modes(mode, action, match):
    env = make(2, invalid_action=mode)
    with pytest.raises(ValueError, match=match) as err:
        env.step(acts(env, lde_rn=action))
    assert "\n" not in str(err.value), "the message is one line"
    assert env.world.truth.steps == 0, "a rejected step moved the world"
    env.close()


@pytest.mark.parametrize("mode", ["remap", "raise"])
@pytest.mark.parametrize(
    ("action", "match"),
    [
        (math.inf, r"^acl: action inf is not an integer"),
        (2.5, r"^acl: action 2.5 is not an integer"),
        (np.float32(np.nan), r"^acl: action nan is not an integer"),
        (True, r"^acl: action True is a bool"),
        ("0", r"^acl: action '0' \(str\) is not in Discrete\(12\)"),
        (12, r"^acl: action 12 is not in Discrete\(12\)"),
        (-1, r"^acl: action -1 is not in Discrete\(12\)"),
        (None, r"^acl: action None \(NoneType\) is not in Discrete\(12\)"),
    ],
    ids=["inf", "2.5", "nan", "bool", "str", "12", "-1", "None"],
)
def test_bad_acl_actions_are_errors_in_both_modes(mode, action, match):
    env = make(3, invalid_action=mode)
    with pytest.raises(ValueError, match=match):
        env.step(acts(env, action))
    assert env.consultations.count == 0, "a rejected step consulted"
    env.close()


@pytest.mark.parametrize("action", [0.0, np.int64(0), np.float64(0.0), np.array(0), np.array([0])])
def test_integral_acl_actions_of_other_types_are_read(action):
    env = make(3, invalid_action="raise")
    info = env.step(acts(env, action))[4]["acl"]
    assert info["acl_action"] == 0 and info["consulted"] == ["lde_mn"], f"{info['acl_action']}"
    env.close()


# -- reset, seeds, close ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", [-1, 1.5, "abc", True, np.float64(3.0), [1]])
def test_bad_seeds_are_one_error_and_change_nothing(seed):
    env = make(3)
    env.step(acts(env, 0))
    env.step(acts(env, MOTOR + FAST))
    before = (env.world.truth.steps, env.consultations.count, env.ends.motor_steps)
    with pytest.raises(ValueError, match=r"^seed must be None or a non-negative integer, got"):
        env.reset(seed=seed)
    after = (env.world.truth.steps, env.consultations.count, env.ends.motor_steps)
    assert after == before == (1, 0, 1), f"a rejected reset changed {before} to {after}"
    assert env.agents, "a rejected reset ended the episode"
    env.close()
    with pytest.raises(ValueError, match=r"^seed must be None or a non-negative integer"):
        marl_attn.parallel_env("paper", seed=seed)


def trajectory(env, seed, steps=40, drive=()):
    """(observation, reward, info) of ``steps`` phase-3 steps after ``reset(seed)``,
    ``drive`` the ACL actions played first, before the reset."""
    for a in drive:
        env.step(acts(env, a))
    obs, infos = env.reset(seed=seed)
    out = [(obs["acl"]["action_mask"].tolist(), obs["lde_ir"].tolist(), infos["acl"]["truth"])]
    plan = [0, IR, MOTOR + MEDIUM, 0, MOTOR + FAST]
    for k in range(steps):
        obs, rewards, _, _, infos = env.step(acts(env, plan[k % len(plan)]))
        out.append((obs["acl"]["observation"].tolist(), obs["lde_ir"].tolist(),
                    rewards["acl"], infos["acl"]["truth"]))  # fmt: skip
    return out


def test_mid_episode_reset_is_a_full_reset():
    fresh = make(3, phases__advisor_noise=0.3)
    want = trajectory(fresh, seed=5)
    used = make(3, phases__advisor_noise=0.3)
    got = trajectory(used, seed=5, drive=[0, IR, MOTOR + LEFT, 0, 1])  # left mid-decision
    assert got == want, "a reset in the middle of an episode differs from a fresh env's"
    fresh.close()
    used.close()


def test_step_and_state_after_close_raise_reset_reopens():
    env = make(1)
    env.step(acts(env))
    env.close()
    with pytest.raises(RuntimeError, match=r"^step\(\) after close\(\): call reset\(\) first"):
        env.step(acts(env))
    assert env._world is None, "the failed step built a new world"
    with pytest.raises(RuntimeError, match=r"^state\(\) after close\(\)"):
        env.state()
    env.reset(seed=0)
    env.step(acts(env))
    assert env.world.truth.steps == 1, "reset after close did not reopen a world"
    env.close()


# -- infos, state ------------------------------------------------------------------------
def check_types(info, where):
    assert set(info) == set(INFO_TYPES), f"{where}: keys {sorted(set(info) ^ set(INFO_TYPES))}"
    for key, kind in INFO_TYPES.items():
        value = info[key]
        assert value is not None, f"{where}: {key} is None"
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        assert ok, f"{where}: {key} is {type(value).__name__}, not {kind.__name__}"
    assert info["lde_beliefs"].shape == (7, 5) and info["lde_beliefs"].dtype == np.float32


@pytest.mark.parametrize("phase", [1, 2, 3])
def test_infos_have_one_type_per_key_in_every_step(phase):
    env = make(phase)
    _, infos = env.reset(seed=0)
    check_types(infos[env.agents[0]], f"phase {phase} reset")
    assert advisor_label(infos[env.agents[0]]) is None
    plan = [0, IR, MOTOR + FAST, 0, 3] if phase == 3 else [None] * 5
    for k, a in enumerate(plan):
        info = env.step(acts(env, a))[4][env.agents[0]]
        check_types(info, f"phase {phase} step {k}")
        assert (info["motor_action"] >= 0) == info["motor_step"], f"{info['motor_action']}"
        if not info["motor_step"]:
            assert (info["motor_reward"], info["reward_reason"], info["chosen_by"]) == (0.0, "", "")
    if phase == 1:
        assert advisor_label(info) == info["advisor_action"] >= 0, "phase 1 carries labels"
    env.close()


@pytest.mark.parametrize("phase", [1, 2, 3])
def test_state_is_in_its_space_and_holds_the_decision(phase):
    env = make(phase)
    env.step(acts(env, 0))
    state = env.state()
    assert env.state_space is env.state_space, "state_space is not one object"
    assert env.state_space.contains(state), f"phase {phase}: state outside {env.state_space}"
    s = env.world.sensing
    sensing = np.concatenate([s.regions.reshape(-1), s.ir]).astype(np.float32)
    np.testing.assert_array_equal(state[:32], sensing)
    if phase == 3:
        c = env.consultations
        np.testing.assert_array_equal(state[32:67], c.beliefs.reshape(-1))
        assert state[67:].tolist() == [1, 0, 0, 0, 0, 0, 0], f"attended {state[67:]}"
    env.close()


def test_every_declared_box_is_finite():
    from gymnasium import spaces

    env = marl_attn.parallel_env("paper", phase=3)
    boxes = []
    for agent in (*LDES, "full_observer", "acl"):
        for space in (env.observation_space(agent), env.action_space(agent)):
            parts = space.spaces.values() if isinstance(space, spaces.Dict) else [space]
            boxes += [p for p in parts if isinstance(p, spaces.Box)]
    for phase in (1, 2, 3):
        boxes.append(env._state_spaces[phase])
    assert len(boxes) == 8 * 3 + 2 + 3, f"{len(boxes)} boxes"
    assert all(np.isfinite(b.low).all() and np.isfinite(b.high).all() for b in boxes)
    assert env.action_space("lde_mn")["expertness"].high.tolist() == [1.0]


# -- the compiled check, the episode count ------------------------------------------------
def test_compiled_normalisation_equals_numpys_bit_for_bit():
    rng = np.random.default_rng(0)
    for dtype in (np.float32, np.float64):
        b = (rng.random((20000, 5)) * rng.random((20000, 1)) ** 3).astype(dtype)
        b[::97] = 0.0
        ok, got, e = _in_bounds_normalised(b, rng.random(20000), 1.0 + 1e-6, 0.0, 1.0)
        want = b.astype(np.float64)
        total = want.sum(axis=1)
        want[total <= 0] = 0.2
        total[total <= 0] = 1.0
        want /= total[:, None]
        assert ok and got.tobytes() == want.tobytes(), f"{dtype.__name__}: not bit for bit"
    bad = np.full((2, 5), 0.2)
    for v, high_e in ((-1e-300, 1.0), (np.nan, 1.0), (1.1, 1.0)):
        bad[1, 3] = v
        assert not _in_bounds_normalised(bad, np.full(2, 0.5), 1.0 + 1e-6, 0.0, high_e)[0]
    assert not _in_bounds_normalised(np.full((2, 5), 0.2), np.array([0.5, 1.5]), 1.1, 0.0, 1.0)[0]


class _Masked:
    """An ACL that always asks for a motor action: masked at each decision's gist."""

    def act(self, observation, info=None):
        return MOTOR + MEDIUM

    def learn(self, *args):
        return None


class _Lde:
    def act(self, observation, info=None):
        return decision(FAST, expertness=2.0)  # out of its Box: clipped, counted

    def learn(self, *args):
        return None


def test_episode_statistics_count_the_fixed_actions():
    env = marl_attn.parallel_env("paper", phase=3, episode__max_motor_steps=5, **START_KW)
    agents = {a: _Lde() for a in LDES} | {"acl": _Masked()}
    stats = run_episode(env, agents, seed=0, learn=False)
    gist = len(env.scenario.perception.gist_ldes)
    # each of the 5 decisions: the gist's looks remapped from the motor action (acl) with
    # 7 clipped LDEs each step, then the motor action (7 clipped LDEs)
    assert stats.motor_steps == 5 and stats.consultations == 5 * gist, f"{stats}"
    assert stats.invalid_actions == 5 * gist * 8 + 5 * 7, f"{stats.invalid_actions}"
    line = stats.to_json()
    assert line["invalid_actions"] == stats.invalid_actions
    assert summarise([stats, EpisodeStats(phase=3)])["invalid_actions_per_episode"] == (
        stats.invalid_actions / 2
    )
    clean = EpisodeStats(phase=3)
    assert "invalid_actions" not in clean.to_json() and "invalid_actions_per_episode" not in (
        summarise([clean])
    ), "a run without invalid actions keeps its metrics keys"
    env.close()
