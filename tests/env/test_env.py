"""The PettingZoo env in numbers (PettingZoo's checkers: test_checkers.py): determinism,
the three phases' semantics, errors that name the agent and its space, episode
ends, phase switching on reset, pickling, rgb_array frames and the human GUI under Xvfb.

Random agents' episodes are made to last the API tests' 500 cycles with overrides (no laps,
no termination on collision or off the road, 600 motor steps).
"""

from __future__ import annotations

import copy
import math
import os
import pickle
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from gui_helpers import start_xvfb, stop
from pinned import GIST_KW, START_KW

import marl_attn
from marl_attn.env.render import INSET_SCALE, WIDTH, camera_inset
from marl_attn.env.task import LDES
from marl_attn.world.epuck import WHEEL_RADIUS
from marl_attn.world.palette import COLOURS, ROAD

LONG = dict(
    episode__laps=0,
    episode__terminate_on_collision=False,
    episode__max_off_road_steps=100000,
    episode__max_motor_steps=600,
    **START_KW,
)
SCENARIOS = ("paper", "winding", "crowded")
FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)
CONSULT = {lde: i for i, lde in enumerate(LDES)}  # ACL action of consulting an LDE
MOTOR = 7  # ACL action of motor action k is MOTOR + k
GIST_ONLY = [1] + [0] * 11
V_FAST = WHEEL_RADIUS * 6.28  # [m/s] of the fast action
REPO = Path(__file__).resolve().parents[2]


# -- helpers ---------------------------------------------------------------------------------
def decision(pref: int | None = None, expertness: float = 1.0, belief=None) -> dict:
    """An LDE's / the full observer's action: a belief preferring ``pref`` (0.8 of it)."""
    if belief is None:
        belief = np.full(5, 0.05, np.float32)
        if pref is not None:
            belief[pref] = 0.8
    return {
        "belief": np.asarray(belief, np.float32),
        "expertness": np.array([expertness], np.float32),
    }


def actions_for(env, default: dict, acl: int | None = None, **per_agent) -> dict:
    """Every live agent's action: ``default`` for the LDEs / full observer, ``acl`` for it."""
    out = {}
    for agent in env.agents:
        out[agent] = acl if agent == "acl" else per_agent.get(agent, default)
    return out


def random_actions(env, obs) -> dict:
    """Sampled actions of every live agent, the ACL's action mask respected."""
    out = {}
    for agent in env.agents:
        space = env.action_space(agent)
        if agent == "acl":
            out[agent] = int(space.sample(mask=obs[agent]["action_mask"]))
        else:
            out[agent] = space.sample()
    return out


def first_difference(a, b, path="") -> str | None:
    """Where two nested observations / infos differ (None if they are equal)."""
    if isinstance(a, dict) or isinstance(b, dict):
        if not (isinstance(a, dict) and isinstance(b, dict)) or set(a) != set(b):
            return f"{path}: keys {sorted(a) if isinstance(a, dict) else a} vs {b}"
        for k in a:
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        ok = np.shape(a) == np.shape(b) and np.array_equal(a, b)
        return None if ok else f"{path}: {a} vs {b}"
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return f"{path}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return None
    return None if a == b else f"{path}: {a!r} vs {b!r}"


def truth_of(infos) -> dict:
    return next(iter(infos.values()))["truth"]


# -- 2. determinism --------------------------------------------------------------------------
def rollout(phase: int, seed: int, steps: int = 500, action_seed: int = 123) -> list:
    env = marl_attn.parallel_env("paper", phase=phase, **LONG)
    obs, infos = env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(action_seed + i)
    trace = [copy.deepcopy((obs, None, infos))]
    for i in range(steps):
        obs, rewards, terms, truncs, infos = env.step(random_actions(env, obs))
        assert env.agents, f"phase {phase}: the episode ended at step {i + 1} of {steps}"
        trace.append(copy.deepcopy((obs, rewards, infos)))
    env.close()
    return trace


@pytest.mark.parametrize("phase", [1, 3])
def test_same_seed_same_episode_other_seed_differs(phase):
    a, b = rollout(phase, seed=7), rollout(phase, seed=7)
    assert len(a) == len(b) == 501, f"trace lengths {len(a)}, {len(b)}"
    for i, ((oa, ra, ia), (ob, rb, ib)) in enumerate(zip(a, b, strict=True)):
        assert set(ia) == set(ib), f"step {i}: info agents {sorted(ia)} vs {sorted(ib)}"
        for agent in ia:
            assert set(ia[agent]) == set(ib[agent]), f"step {i} {agent}: info keys differ"
        d = first_difference(truth_of(ia), truth_of(ib), "truth")
        assert d is None, f"phase {phase} step {i}: same seed, truth differs at {d}"
        d = first_difference((oa, ra, ia), (ob, rb, ib), "(obs, rewards, infos)")
        assert d is None, f"phase {phase} step {i}: same seed differs at {d}"
    if phase == 3:
        motor = sum(1 for _, _, inf in a[1:] if inf["acl"]["motor_step"])
        assert 40 < motor < 400, f"phase 3: {motor} motor steps in 500 random decision steps"
    c = rollout(phase, seed=8, steps=50)
    ir_a, ir_c = a[0][0]["lde_ir"], c[0][0]["lde_ir"]
    assert not np.array_equal(ir_a, ir_c), f"seeds 7 and 8 give the same IR {ir_a}"
    diffs = sum(first_difference(x[0], y[0]) is not None for x, y in zip(a[:51], c, strict=True))
    assert diffs == 51, f"seeds 7 and 8: only {diffs} of 51 observations differ (IR noise)"


# -- 3. phase semantics ----------------------------------------------------------------------
def test_phase1_scripted_advisor_drives():
    env = marl_attn.parallel_env("paper", phase=1, phases__advisor_noise=0.0,
                                 phases__advisor_excursions__probability=0.0)
    env.reset(seed=0)
    acts = actions_for(env, decision(SLOW, 1.0))  # ignored: the advisor drives
    footprint, collisions, by, moved = [], 0, set(), 0
    for i in range(200):
        _, _, terms, truncs, infos = env.step(acts)
        info = infos["lde_mn"]
        assert not (any(terms.values()) or any(truncs.values())), f"ended at {i}: {info['end']}"
        by.add(info["chosen_by"])
        footprint.append(info["truth"]["footprint_on_road"])
        collisions += info["truth"]["collision"]
        moved += info["motor_action"] != SLOW
    env.close()
    assert by == {"advisor"}, f"chosen_by {by}, expected only 'advisor'"
    assert collisions == 0, f"{collisions} collisions in 200 steps of the scripted advisor"
    assert np.mean(footprint) > 0.98, f"footprint_on_road mean {np.mean(footprint):.4f} <= 0.98"
    assert moved > 100, f"only {moved} of 200 actions differ from the agents' 'slow'"


def test_phase1_perturbations_run_random_actions_and_keep_the_advisors_label():
    env = marl_attn.parallel_env("paper", phase=1, phases__advisor_noise=0.3,
                                 phases__advisor_excursions__probability=0.0)
    env.reset(seed=0)
    acts = actions_for(env, decision(SLOW, 1.0))
    noise = labelled = 0
    for _ in range(100):
        _, _, terms, truncs, infos = env.step(acts)
        info = infos["lde_mn"]
        labelled += info["advisor_action"] is not None
        if info["chosen_by"] == "noise":
            noise += 1
            assert info["motor_action"] != info["advisor_action"]
        else:
            assert info["motor_action"] == info["advisor_action"]
        if not env.agents:
            env.reset()
    env.close()
    # 30% perturbed, of which 4 in 5 differ from the advisor: about 24 of 100.
    assert 10 <= noise <= 40, f"{noise} perturbed steps of 100 at advisor_noise 0.3"
    assert labelled == 100, "every phase-1 motor step carries the advisor's label"


@pytest.mark.parametrize("phase", [2, 3])
def test_advisor_labels_in_phases_2_and_3_label_without_driving(phase):
    from marl_attn.advisors import ScriptedAdvisor

    def run(labels):
        env = marl_attn.parallel_env(
            "paper", phase=phase, phases__advisor_labels=labels, fusion="full_observer",
            perception__gist=None,
            **START_KW,
        )  # fmt: skip
        env.reset(seed=0)
        twin = ScriptedAdvisor.for_world(env.world)  # the same advisor, asked the same states
        out = []
        while len(out) < 30:
            want = twin(env.world.truth, env.world.sensing)
            acts = actions_for(env, decision(SLOW), MOTOR + SLOW)
            _, _, _, _, infos = env.step(acts)
            info = infos[LDES[0]]
            assert info["motor_step"] and info["motor_action"] == SLOW, f"{info['chosen_by']}"
            out.append((info["advisor_action"], want))
        env.close()
        return out

    labelled = run([phase])
    assert all(label == want for label, want in labelled), f"labels {labelled}"
    assert sum(label != SLOW for label, _ in labelled) >= 20, f"labels {labelled}"
    assert {label for label, _ in run([])} == {-1}, "labels without advisor_labels"


def test_phase1_any_advisor_callable_drives():
    env = marl_attn.parallel_env("paper", phase=1, advisor=lambda truth, sensing: MEDIUM)
    env.reset(seed=0)
    for _ in range(3):
        _, rewards, _, _, infos = env.step(actions_for(env, decision(FAST, 0.9)))
        info = infos["lde_mn"]
        assert (info["motor_action"], info["chosen_by"]) == (MEDIUM, "advisor"), f"{info}"
        assert info["truth"]["speed"] == pytest.approx(WHEEL_RADIUS * 4.2), "not at medium"
        assert set(rewards.values()) == {info["motor_reward"]}, f"rewards {rewards}"
    env.close()


def test_phase2_max_expertness():
    env = marl_attn.parallel_env("paper", phase=2, **LONG)
    env.reset(seed=0)
    acts = actions_for(env, decision(SLOW, 0.1), full_observer=decision(FAST, 0.5))
    _, rewards, _, _, infos = env.step(acts)
    info = infos["full_observer"]
    assert (info["motor_action"], info["motor_action_name"]) == (FAST, "fast"), f"{info}"
    assert info["chosen_by"] == "full_observer", f"chosen_by {info['chosen_by']}"
    assert info["truth"]["speed"] == pytest.approx(V_FAST), f"speed {info['truth']['speed']}"
    assert set(rewards) == set(env.agents) and len(set(rewards.values())) == 1, f"{rewards}"
    acts = actions_for(env, decision(SLOW, 0.5), full_observer=decision(FAST, 0.1))
    info = env.step(acts)[4]["lde_mn"]
    assert (info["motor_action"], info["chosen_by"]) == (SLOW, "lde_mn"), (
        f"swapped expertness: {info['motor_action']} by {info['chosen_by']}, expected slow by "
        "lde_mn (the first of the tied LDEs)"
    )
    acts = actions_for(env, decision(SLOW, 0.4), lde_ir=decision(LEFT, 0.8))
    info = env.step(acts)[4]["lde_mn"]
    assert (info["motor_action"], info["chosen_by"]) == (LEFT, "lde_ir"), f"{info}"
    env.close()


def test_phase2_product_of_beliefs():
    env = marl_attn.parallel_env("paper", phase=2, fusion="product", **LONG)
    env.reset(seed=0)
    lde = decision(belief=[0.15, 0.1, 0.1, 0.4, 0.25], expertness=0.0)
    fo = decision(belief=[0.6, 0.1, 0.1, 0.1, 0.1], expertness=1.0)
    want = np.argmax(np.array([0.15, 0.1, 0.1, 0.4, 0.25]) ** 7 * [0.6, 0.1, 0.1, 0.1, 0.1])
    assert want == MEDIUM, "the constructed product prefers medium"
    info = env.step(actions_for(env, lde, full_observer=fo))[4]["lde_mn"]
    assert (info["motor_action"], info["chosen_by"]) == (MEDIUM, "product"), (
        f"product of 7 x medium-leaning and 1 fast-leaning belief: {info['motor_action']} by "
        f"{info['chosen_by']}, expected medium by 'product' (expertness ignored)"
    )
    env.close()


@pytest.mark.parametrize("driver", ["full_observer", "lde_rf"])
def test_phase2_single_agent_fusion(driver):
    env = marl_attn.parallel_env("paper", phase=2, fusion=driver, **LONG)
    env.reset(seed=0)
    acts = actions_for(env, decision(FAST, 1.0), **{driver: decision(LEFT, 0.0)})
    info = env.step(acts)[4]["lde_mn"]
    assert (info["motor_action"], info["chosen_by"]) == (LEFT, driver), (
        f"fusion={driver!r}: {info['motor_action']} by {info['chosen_by']}, expected left"
    )
    env.close()


def test_phase3_consultations_and_motor_steps():
    env = marl_attn.parallel_env("paper", phase=3, invalid_action="raise", **LONG, **GIST_KW)
    obs, infos = env.reset(seed=0)
    assert env.agents == [*LDES, "acl"], f"phase 3 agents {env.agents}"
    assert obs["acl"]["action_mask"].tolist() == GIST_ONLY, f"{obs['acl']['action_mask']}"
    truth0 = truth_of(infos)
    # the gist: MN's belief of this step goes into row 0, at MN's cost
    mn_belief = np.array([0.3, 0.1, 0.2, 0.15, 0.05], np.float32)
    acts = actions_for(env, decision(FAST), CONSULT["lde_mn"], lde_mn=decision(belief=mn_belief))
    obs, rewards, terms, truncs, infos = env.step(acts)
    want_row0 = (mn_belief.astype(np.float64) / mn_belief.sum()).astype(np.float32)
    np.testing.assert_allclose(obs["acl"]["observation"][0], want_row0, rtol=1e-6, atol=0)
    assert not obs["acl"]["observation"][1:].any(), "rows of unconsulted LDEs are not zero"
    assert obs["acl"]["attended"].tolist() == [1, 0, 0, 0, 0, 0, 0], f"{obs['acl']['attended']}"
    assert rewards["acl"] == -1.5, f"the gist (MN) cost {rewards['acl']}, expected -1.5"
    assert all(rewards[a] == 0.0 for a in LDES), f"LDE rewards on a consultation: {rewards}"
    info = infos["acl"]
    assert info["motor_step"] is False and info["motor_action"] == -1, f"{info}"
    assert (info["consultations"], info["consulted"]) == (1, ["lde_mn"]), f"{info}"
    assert info["perceptual_cost"] == -1.5, f"info perceptual_cost {info['perceptual_cost']}"
    t1 = truth_of(infos)
    assert (t1["x"], t1["y"], t1["steps"]) == (truth0["x"], truth0["y"], truth0["steps"]), (
        "a consultation moved the world"
    )
    assert obs["acl"]["action_mask"].tolist() == [0] + [1] * 11, "mask after the gist"
    # IR: row 6, at -0.5; MN's row keeps the belief given when it was consulted
    ir_belief = np.array([0.0, 0.5, 0.5, 0.0, 0.0], np.float32)
    acts = actions_for(env, decision(SLOW), CONSULT["lde_ir"], lde_ir=decision(belief=ir_belief))
    obs, rewards, *_, infos = env.step(acts)
    assert rewards["acl"] == -0.5, f"consulting IR cost {rewards['acl']}, expected -0.5"
    np.testing.assert_allclose(obs["acl"]["observation"][6], ir_belief, rtol=1e-6)
    np.testing.assert_allclose(obs["acl"]["observation"][0], want_row0, rtol=1e-6)
    assert infos["acl"]["consultations"] == 2, f"consultations {infos['acl']['consultations']}"
    # MN again: masked, an error naming the agent and the mask; nothing changes
    with pytest.raises(ValueError, match=r"acl: action 0 \(consult lde_mn\) is masked") as ei:
        env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))
    assert "already consulted" in str(ei.value) and "allowed: [1, 2, 3, 4, 5, " in str(ei.value)
    assert env.consultations.count == 2, "a rejected action changed the decision"
    # a motor action: the world moves one period, the motor reward goes to the ACL and LDEs
    obs, rewards, terms, truncs, infos = env.step(actions_for(env, decision(FAST), MOTOR + FAST))
    info = infos["acl"]
    t2 = info["truth"]
    assert t2["steps"] == t1["steps"] + 1, f"world steps {t1['steps']} -> {t2['steps']}"
    assert math.hypot(t2["x"] - t1["x"], t2["y"] - t1["y"]) == pytest.approx(V_FAST * 0.2, 1e-3)
    assert info["motor_step"] is True and info["motor_action"] == FAST, f"{info}"
    assert info["chosen_by"] == "acl", f"chosen_by {info['chosen_by']}"
    assert info["consultations"] == 2, f"at the motor step: {info['consultations']}, expected 2"
    assert info["consulted"] == ["lde_mn", "lde_ir"], f"consulted {info['consulted']}"
    assert set(rewards.values()) == {info["motor_reward"]}, f"rewards {rewards}"
    assert info["motor_reward"] <= 0.0, f"motor reward {info['motor_reward']} > 0"
    assert not obs["acl"]["observation"].any(), "the observation was not reset"
    assert not obs["acl"]["attended"].any(), "the attended flags were not reset"
    assert obs["acl"]["action_mask"].tolist() == GIST_ONLY, "mask of a new decision"
    assert env.consultations.count == 0, "the new decision's count"
    # all seven: then only motor actions remain
    for lde in LDES:
        obs, rewards, *_, infos = env.step(actions_for(env, decision(FAST), CONSULT[lde]))
    assert obs["acl"]["action_mask"].tolist() == [0] * 7 + [1] * 5, (
        f"mask after all seven: {obs['acl']['action_mask']}"
    )
    assert obs["acl"]["attended"].tolist() == [1] * 7, f"{obs['acl']['attended']}"
    assert infos["acl"]["consultations"] == 7, f"{infos['acl']['consultations']}"
    assert truth_of(infos)["steps"] == t2["steps"], "consultations moved the world"
    _, _, _, _, infos = env.step(actions_for(env, decision(FAST), MOTOR + SLOW))
    assert infos["acl"]["consultations"] == 7, "the decision just ended had 7 consultations"
    assert infos["acl"]["truth"]["steps"] == t2["steps"] + 1, "the motor action did not move"
    env.close()


def test_phase3_costs_of_every_lde():
    env = marl_attn.parallel_env("paper", phase=3, **LONG, **GIST_KW)
    env.reset(seed=0)
    costs = {}
    for lde in LDES:
        costs[lde] = env.step(actions_for(env, decision(FAST), CONSULT[lde]))[1]["acl"]
    want = dict(zip(LDES, [-1.5, -2.0, -2.0, -1.5, -2.0, -2.0, -0.5], strict=True))
    assert costs == want, f"consultation costs {costs}, expected the paper's {want}"
    env.close()


def test_phase3_without_gist_any_action_starts_a_decision():
    env = marl_attn.parallel_env("paper", phase=3, perception__gist=None, **LONG)
    obs, _ = env.reset(seed=0)
    assert obs["acl"]["action_mask"].tolist() == [1] * 12, f"{obs['acl']['action_mask']}"
    obs, rewards, *_, infos = env.step(actions_for(env, decision(FAST), MOTOR + MEDIUM))
    info = infos["acl"]
    assert info["motor_step"] and info["consultations"] == 0, f"{info}"
    assert rewards["acl"] == info["motor_reward"], f"rewards {rewards}"
    _, rewards, *_ = env.step(actions_for(env, decision(FAST), CONSULT["lde_rf"]))
    assert rewards["acl"] == -2.0, f"first consultation (RF) cost {rewards['acl']}"
    env.close()


def test_phase3_gist_of_two_ldes_is_consulted_in_order_then_the_choice_is_free():
    env = marl_attn.parallel_env("paper", phase=3, perception__gist=["lde_mn", "lde_ir"], **LONG)
    obs, _ = env.reset(seed=0)
    for _decision in range(2):
        assert obs["acl"]["action_mask"].tolist() == [1] + [0] * 11, "first: MN only"
        obs, rewards, *_ = env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))
        assert rewards["acl"] == -1.5, f"the gist's MN cost {rewards['acl']}"
        assert obs["acl"]["action_mask"].tolist() == [0] * 6 + [1] + [0] * 5, "then IR only"
        obs, rewards, *_, infos = env.step(actions_for(env, decision(FAST), CONSULT["lde_ir"]))
        assert rewards["acl"] == -0.5, f"the gist's IR cost {rewards['acl']}"
        assert infos["acl"]["consultations"] == 2
        assert obs["acl"]["action_mask"].tolist() == [0] + [1] * 5 + [0] + [1] * 5, "free"
        obs, *_, infos = env.step(actions_for(env, decision(FAST), MOTOR + MEDIUM))
        assert infos["acl"]["motor_step"], "a motor action ends the decision"
    env.close()


def test_phase3_other_gist_and_free_gist():
    env = marl_attn.parallel_env("paper", phase=3, perception__gist="lde_ir", **LONG)
    obs, _ = env.reset(seed=0)
    assert obs["acl"]["action_mask"].tolist() == [0] * 6 + [1] + [0] * 5, "gist lde_ir mask"
    r = env.step(actions_for(env, decision(FAST), CONSULT["lde_ir"]))[1]["acl"]
    assert r == -0.5, f"gist lde_ir cost {r}"
    env.close()
    env = marl_attn.parallel_env(
        "paper", phase=3, perception__gist_charged=False, **LONG, **GIST_KW
    )
    env.reset(seed=0)
    _, rewards, *_, infos = env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))
    assert rewards["acl"] == 0.0, f"an uncharged gist cost {rewards['acl']}"
    assert infos["acl"]["consultations"] == 1, "the free gist is still counted"
    r = env.step(actions_for(env, decision(FAST), CONSULT["lde_mf"]))[1]["acl"]
    assert r == -1.5, f"MF after a free gist cost {r}, expected -1.5"
    env.step(actions_for(env, decision(FAST), MOTOR + FAST))
    r = env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))[1]["acl"]
    assert r == 0.0, f"the next decision's gist cost {r}"
    env.close()


# -- 4. errors -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def env2():
    env = marl_attn.parallel_env("paper", phase=2, invalid_action="raise", **LONG)
    env.reset(seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def env3():
    env = marl_attn.parallel_env("paper", phase=3, invalid_action="raise", **LONG, **GIST_KW)
    env.reset(seed=0)
    yield env
    env.close()


def test_missing_agent_key_names_it_and_its_space(env2, env3):
    acts = actions_for(env2, decision(FAST))
    del acts["lde_rf"]
    with pytest.raises(KeyError, match=r"no action for 'lde_rf'.*Dict\('belief': Box\(0.0, 1.0"):
        env2.step(acts)
    acts = actions_for(env3, decision(FAST), 0)
    del acts["acl"]
    with pytest.raises(KeyError, match=r"no action for 'acl'.*Discrete\(12\)"):
        env3.step(acts)


def test_unknown_and_not_live_agent_keys(env2):
    acts = {**actions_for(env2, decision(FAST)), "robot": decision(FAST)}
    with pytest.raises(KeyError, match=r"'robot', which is not an agent"):
        env2.step(acts)
    acts = {**actions_for(env2, decision(FAST)), "acl": 7}
    with pytest.raises(KeyError, match=r"'acl', which is not live in phase 2"):
        env2.step(acts)
    env1 = marl_attn.parallel_env("paper", phase=1, **LONG)
    env1.reset(seed=0)
    with pytest.raises(KeyError, match=r"'acl', which is not live in phase 1"):
        env1.step({**actions_for(env1, decision(FAST)), "acl": 7})
    env1.close()


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (
            decision(belief=[0.25, 0.25, 0.25, 0.25]),
            r"lde_ln: belief must have 5 values.*Box\(0.0, 1.0, \(5,\)",
        ),
        (
            decision(belief=[1.5, 0.0, 0.0, 0.0, 0.0]),
            r"lde_ln: belief .*1\.5.*Box\(0.0, 1.0, \(5,\)",
        ),
        (decision(FAST, -1.0), r"lde_ln: expertness -1.0 is outside Box\(0.0, 1.0, \(1,\)"),
        (decision(FAST, 1.5), r"lde_ln: expertness 1.5 is outside Box\(0.0, 1.0, \(1,\)"),
        (decision(belief=[np.nan, 0.2, 0.2, 0.2, 0.2]), r"lde_ln: belief has NaN"),
        (decision(belief=[-0.1, 0.2, 0.2, 0.2, 0.2]), r"lde_ln: belief \[-0.1.* is outside Box"),
        ({"belief": [0.2] * 5}, r"lde_ln: action must be a dict with 'belief' and 'expertness'"),
        (3, r"lde_ln: action must be a dict .*expected Dict\('belief'"),
    ],
    ids=["4-values", "1.5", "neg-expertness", "expertness-1.5", "nan", "negative", "no-expertness",
         "int"],
)
def test_decision_outside_its_space(env2, action, match):
    steps = env2.world.truth.steps
    with pytest.raises(ValueError, match=match):
        env2.step(actions_for(env2, decision(FAST), lde_ln=action))
    assert env2.world.truth.steps == steps, "a rejected step moved the world"


@pytest.mark.parametrize("action", [12, -1, "x", 2.5, None])
def test_acl_action_outside_discrete12(env3, action):
    with pytest.raises(ValueError, match=r"acl: action .* Discrete\(12\)"):
        env3.step(actions_for(env3, decision(FAST), action))


def test_masked_acl_action(env3):
    assert env3.consultations.count == 0, "env3 is at the start of a decision"
    with pytest.raises(ValueError, match=r"acl: action 3 \(consult lde_mf\) is masked.*gist"):
        env3.step(actions_for(env3, decision(FAST), CONSULT["lde_mf"]))
    with pytest.raises(ValueError, match=r"acl: action 7 \(motor fast\) is masked.*allowed: \[0\]"):
        env3.step(actions_for(env3, decision(FAST), MOTOR + FAST))


@pytest.mark.parametrize("phase", [0, 4, True, "2", None])
def test_bad_phase(phase):
    with pytest.raises(ValueError, match=r"phase must be 1, 2 or 3, got"):
        marl_attn.parallel_env("paper", phase=phase)


def test_bad_render_mode_and_fusion():
    with pytest.raises(ValueError, match=r"render_mode 'rgb' is not one of .*rgb_array"):
        marl_attn.parallel_env("paper", render_mode="rgb")
    with pytest.raises(ValueError, match=r"fusion 'mean' is not one of .*max_expertness"):
        marl_attn.parallel_env("paper", phase=2, fusion="mean")


def test_reset_with_a_bad_phase():
    env = marl_attn.parallel_env("paper", phase=1)
    with pytest.raises(ValueError, match=r"phase must be 1, 2 or 3, got 4"):
        env.reset(options={"phase": 4})
    assert env.phase == 1, f"a rejected reset changed the phase to {env.phase}"
    env.close()


# -- 5. episode ends -------------------------------------------------------------------------
def test_truncation_ends_all_agents_together():
    env = marl_attn.parallel_env("paper", phase=2, **{**LONG, "episode__max_motor_steps": 5})
    env.reset(seed=0)
    acts = actions_for(env, decision(MEDIUM))
    for i in range(4):
        _, _, terms, truncs, _ = env.step(acts)
        assert not any(terms.values()) and not any(truncs.values()), f"ended at step {i + 1}"
    _, rewards, terms, truncs, infos = env.step(acts)
    agents = [*LDES, "full_observer"]
    assert sorted(truncs) == sorted(agents) and all(truncs.values()), f"truncations {truncs}"
    assert not any(terms.values()), f"a time limit terminated: {terms}"
    assert sorted(rewards) == sorted(agents), f"rewards for {sorted(rewards)}"
    assert infos["lde_mn"]["end"] == "max_motor_steps", f"end {infos['lde_mn']['end']!r}"
    assert env.agents == [], f"agents after the end: {env.agents}"
    with pytest.raises(RuntimeError, match=r"after the episode ended.*reset"):
        env.step(acts)
    env.close()


def test_phase3_truncation_counts_motor_steps_only():
    env = marl_attn.parallel_env(
        "paper", phase=3, **{**LONG, **GIST_KW, "episode__max_motor_steps": 2}
    )
    env.reset(seed=0)
    plan = [CONSULT["lde_mn"], MOTOR + FAST, CONSULT["lde_mn"], CONSULT["lde_ir"], MOTOR + FAST]
    for i, a in enumerate(plan):
        _, _, terms, truncs, infos = env.step(actions_for(env, decision(FAST), a))
        ended = all(truncs.values())
        assert ended == (i == len(plan) - 1), f"step {i + 1} ({a}): truncated {truncs}"
        assert not any(terms.values()), f"terminated at step {i + 1}"
    assert sorted(truncs) == sorted([*LDES, "acl"]), f"truncations for {sorted(truncs)}"
    assert infos["acl"]["truth"]["steps"] == 2, f"{infos['acl']['truth']['steps']} motor steps"
    assert env.agents == [], f"agents after the end: {env.agents}"
    env.close()


OBSTACLE_AHEAD = {"obstacles": [{"arc_length": 0.4, "lane": 0}]}


def drive_fast_into_obstacle(**kw):
    env = marl_attn.parallel_env(
        "paper", phase=2, fusion="full_observer", overrides=OBSTACLE_AHEAD, **START_KW, **kw
    )
    env.reset(seed=0)
    acts = actions_for(env, decision(SLOW, 0.9), full_observer=decision(FAST, 0.0))
    for i in range(60):
        out = env.step(acts)
        if out[1]["lde_mn"] == -10.0 or not env.agents:
            return env, i + 1, out
    env.close()
    raise AssertionError("no collision in 60 fast steps towards an obstacle 0.4 m ahead")


def test_collision_terminates_all_agents():
    env, n, (_, rewards, terms, truncs, infos) = drive_fast_into_obstacle()
    info = infos["full_observer"]
    assert info["end"] == "collision", f"end {info['end']!r} after {n} steps"
    assert info["truth"]["collision"] and info["reward_reason"] == "collision", f"{info}"
    assert all(terms.values()) and len(terms) == 8, f"terminations {terms}"
    assert not any(truncs.values()), f"truncations {truncs}"
    assert set(rewards.values()) == {-10.0}, f"collision rewards {rewards}"
    assert 8 <= n <= 25, f"collision after {n} fast steps (0.326 m gap / 0.025 m a step)"
    assert env.agents == [], f"agents after the collision: {env.agents}"
    env.close()


def test_collision_does_not_terminate_when_disabled():
    env, n, (_, rewards, terms, _, infos) = drive_fast_into_obstacle(
        episode__terminate_on_collision=False
    )
    assert set(rewards.values()) == {-10.0}, f"collision rewards {rewards}"
    assert not any(terms.values()) and len(env.agents) == 8, f"terminated: {terms}"
    assert infos["lde_mn"]["end"] == "", f"end {infos['lde_mn']['end']!r}"
    env.close()


# -- 6. phase switching ----------------------------------------------------------------------
def test_reset_switches_phase():
    env = marl_attn.parallel_env("paper", phase=1, **LONG)
    spaces = {
        a: (env.observation_space(a), env.action_space(a)) for a in [*LDES, "full_observer", "acl"]
    }
    obs, infos = env.reset(seed=0, options={"phase": 3})
    assert env.phase == 3, f"phase {env.phase}"
    assert env.agents == env.possible_agents == [*LDES, "acl"], f"agents {env.agents}"
    assert sorted(obs) == sorted(env.agents), f"observations for {sorted(obs)}"
    assert infos["acl"]["phase"] == 3, f"info phase {infos['acl']['phase']}"
    assert obs["acl"]["action_mask"].tolist() == GIST_ONLY, "phase 3 ACL mask after the switch"
    for a, (o, s) in spaces.items():
        assert env.observation_space(a) is o and env.action_space(a) is s, f"{a}'s spaces"
    assert env.observation_space("full_observer").shape == (32,), "full observer's space"
    _, rewards, *_ = env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))
    assert rewards["acl"] == -1.5, f"gist cost after the switch {rewards['acl']}"
    obs, _ = env.reset(seed=0, options={"phase": 2})
    assert env.agents == env.possible_agents == [*LDES, "full_observer"], f"{env.agents}"
    assert "acl" not in obs, "an ACL observation in phase 2"
    env.close()


# -- 7. pickling -----------------------------------------------------------------------------
def test_pickle_before_and_after_reset():
    env = marl_attn.parallel_env("paper", phase=1, seed=5, episode__max_motor_steps=9)
    before = pickle.loads(pickle.dumps(env))
    obs, _ = env.reset(seed=11)
    after = pickle.loads(pickle.dumps(env))
    for name, cp in (("before", before), ("after", after)):
        assert cp.scenario.episode.max_motor_steps == 9, f"{name}: the overrides were lost"
        assert cp.phase == 1 and cp._world is None, f"{name}: phase {cp.phase} or a live world"
        cobs, _ = cp.reset(seed=11)
        d = first_difference(obs, cobs)
        assert d is None, f"the copy made {name} reset differs in its first observation: {d}"
        for _ in range(3):
            _, rewards, *_ = cp.step(actions_for(cp, decision(FAST)))
        assert cp.world.truth.steps == 3, f"{name}: copy ran {cp.world.truth.steps} steps"
        cp.close()
    env.close()


# -- 8. rgb_array frames ---------------------------------------------------------------------
def inset_of(frame: np.ndarray, classes: np.ndarray):
    h = classes.shape[0] * INSET_SCALE + 4
    w = classes.shape[1] * INSET_SCALE + 4
    return frame[8 : 8 + h, WIDTH - 8 - w : WIDTH - 8]


def region_pixels(env, inset: np.ndarray, region: int) -> np.ndarray:
    """(n, 3) inset pixels of a region, its grey outline left out."""
    cam = env.world.camera
    shape = env.world.sensing.classes.shape
    rid = cam.region_id.reshape(shape).repeat(INSET_SCALE, 0).repeat(INSET_SCALE, 1)
    px = inset[2:-2, 2:-2][rid == region]
    return px[(px != (120, 120, 120)).any(axis=1)]


TINTED = {tuple((c * 0.55 + np.array([255, 230, 0]) * 0.45).astype(int)) for c in COLOURS}


def tinted_fraction(px: np.ndarray) -> float:
    return float(np.mean([tuple(int(v) for v in p) in TINTED for p in px]))


def test_rgb_array_frame_and_inset():
    env = marl_attn.parallel_env("paper", phase=1, render_mode="rgb_array", **LONG)
    env.reset(seed=0)
    env.step(actions_for(env, decision(FAST)))
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8, f"{frame.shape} {frame.dtype}"
    colours = len(np.unique(frame.reshape(-1, 3), axis=0))
    assert colours > 20, f"the frame has {colours} colours"
    classes = env.world.sensing.classes
    inset = inset_of(frame, classes)
    want = camera_inset(classes, env.world.camera.region_id, [])
    assert np.array_equal(inset, want), "the inset is not the camera's class map"
    road = (inset[2:-2, 2:-2] == COLOURS[ROAD]).all(axis=-1).mean()
    assert road > 0.2, f"road colour on {road:.2f} of the inset"
    assert road == pytest.approx((classes == ROAD).mean(), abs=0.05), "road share of the inset"
    assert tinted_fraction(inset.reshape(-1, 3)) == 0.0, "a tint with nothing consulted"
    env.close()


def test_rgb_array_phase3_highlights_consulted_regions():
    env = marl_attn.parallel_env("paper", phase=3, render_mode="rgb_array", **LONG, **GIST_KW)
    env.reset(seed=0)
    env.step(actions_for(env, decision(FAST), CONSULT["lde_mn"]))
    inset = inset_of(env.render(), env.world.sensing.classes)
    got = {r: tinted_fraction(region_pixels(env, inset, r)) for r in range(6)}
    assert got == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0}, f"after the gist: {got}"
    env.step(actions_for(env, decision(FAST), CONSULT["lde_lf"]))
    frame = env.render()
    inset = inset_of(frame, env.world.sensing.classes)
    got = {r: tinted_fraction(region_pixels(env, inset, r)) for r in range(6)}
    assert got == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 1.0, 5: 0.0}, f"after MN and LF: {got}"
    road_tint = tuple((COLOURS[ROAD] * 0.55 + np.array([255, 230, 0]) * 0.45).astype(int))
    lf = region_pixels(env, inset, 4)
    assert (lf == road_tint).all(axis=1).any(), f"no tinted road {road_tint} in LF"
    env.step(actions_for(env, decision(FAST), CONSULT["lde_ir"]))  # IR has no region
    inset = inset_of(env.render(), env.world.sensing.classes)
    got = {r: tinted_fraction(region_pixels(env, inset, r)) for r in range(6)}
    assert got == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 1.0, 5: 0.0}, f"after IR: {got}"
    env.close()


# -- 9. the human GUI under Xvfb -------------------------------------------------------------
HUMAN = textwrap.dedent(
    """
    import numpy as np, pybullet, marl_attn
    env = marl_attn.parallel_env("paper", phase=1, render_mode="human")
    assert env._world is None, "the world connected before reset"
    env.reset(seed=0)
    act = {"belief": np.full(5, 0.2, np.float32), "expertness": np.ones(1, np.float32)}
    for _ in range(5):
        env.step({a: act for a in env.agents})
    out = env.render()
    method = env.world.client.getConnectionInfo()["connectionMethod"]
    print("RESULT", out is None, method == pybullet.GUI, method, env.world.truth.steps)
    env.close()
    """
)


def test_human_render_under_xvfb():
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        # CI installs it (.ci/run), so there a missing Xvfb is a failure, not a skip.
        if os.environ.get("CI"):
            pytest.fail("install Debian's xvfb (apt-get install -y xvfb)")
        pytest.skip("the human render mode needs Xvfb: install Debian's xvfb")
    server, display = start_xvfb(time.time() + 10.0)
    try:
        env = {**os.environ, "DISPLAY": display}
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
        run = subprocess.run(
            [sys.executable, "-c", HUMAN],
            env=env,
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=60,
        )
        lines = [x for x in run.stdout.splitlines() if x.startswith("RESULT")]
        assert run.returncode == 0 and lines, (
            f"human render run exited {run.returncode}:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}"
        )
        _, none, gui, method, steps = lines[-1].split()
        assert none == "True", "render() in human mode did not return None"
        assert gui == "True", f"connection method {method}, expected pybullet.GUI (1)"
        assert steps == "5", f"{steps} world steps after 5 env steps"
    finally:
        stop(server)
