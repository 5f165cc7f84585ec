"""The agents that plug into the env: what the ACL and the LDEs learn, with numbers."""

from __future__ import annotations

import numpy as np
import pytest

import marl_attn
from marl_attn.agents.acl import ACLAgent
from marl_attn.agents.lde import LDEAgent
from marl_attn.agents.protocol import Agent
from marl_attn.env.fusion import Consultations, product_of_beliefs

# -- a synthetic attention problem -----------------------------------------------------------
# Situation A (60%): every LDE sees the right action; the gist (MN) is enough.
# Situation B (40%): MN mildly points at a wrong action, MF and IR see the right one, the
# others see nothing. The cheapest sufficient look is IR (-0.5): 2 consultations with the gist.


def _onehotish(a: int, conf: float) -> np.ndarray:
    b = np.full(5, (1 - conf) / 4)
    b[a] = conf
    return b


def _situation(rng) -> tuple[int, np.ndarray, str]:
    a = int(rng.integers(5))
    if rng.random() < 0.6:
        beliefs, kind = np.stack([_onehotish(a, 0.8) for _ in range(7)]), "A"
    else:
        flat = np.full(5, 0.2)
        beliefs = np.stack(
            [_onehotish((a + 1) % 5, 0.4), flat, flat, _onehotish(a, 0.7), flat, flat]
            + [_onehotish(a, 0.9)]
        )
        kind = "B"
    beliefs = beliefs + rng.random((7, 5)) * 0.02
    return a, beliefs / beliefs.sum(1, keepdims=True), kind


def _obs(c: Consultations) -> dict:
    return {"observation": c.beliefs.copy(), "attended": c.attended.copy(), "action_mask": c.mask()}


def _run(agent: ACLAgent, n: int, rng, learn: bool, td: bool):
    """n decisions; returns (mean consultations per kind, accuracy vs the true action)."""
    c = Consultations(gist=0)
    counts: dict[str, list[int]] = {"A": [], "B": []}
    correct = []
    for _ in range(n):
        a, beliefs, kind = _situation(rng)
        c.new_decision()
        while True:
            obs = _obs(c)
            act = agent.act(obs)
            motor = act >= 7
            if motor:
                r = (0.0 if act - 7 == a else -10.0) if td else 0.0
            else:
                r = agent.costs[act]
                c.consult(act, beliefs[act])
            info = {"motor_step": motor, "lde_beliefs": beliefs}
            if learn:
                agent.learn(obs, act, r, _obs(c), td and motor, False, info)
            if motor:
                counts[kind].append(c.count)
                correct.append(act - 7 == a)
                break
    return {k: float(np.mean(v)) for k, v in counts.items()}, float(np.mean(correct))


@pytest.mark.parametrize("mode", ["hindsight", "td"])
def test_acl_learns_whom_to_consult(mode):
    rng = np.random.default_rng(0)
    agent = ACLAgent(mode=mode, explore_decisions=3000, seed=0)
    _run(agent, 5000, rng, learn=True, td=mode == "td")
    agent.greedy = True
    counts, acc = _run(agent, 1000, rng, learn=False, td=mode == "td")
    assert acc >= 0.95, f"{mode}: accuracy {acc:.3f}"
    assert counts["A"] == pytest.approx(1.0, abs=0.05), f"{mode}: {counts} (A needs the gist only)"
    assert counts["B"] == pytest.approx(2.0, abs=0.1), f"{mode}: {counts} (B needs one more look)"


def test_an_acl_on_the_consulted_beliefs_side_by_side_learns_whom_to_consult(tmp_path):
    """``state="beliefs"``: inside an attended set the state is the consulted beliefs, 5
    numbers each (eq. 6 without the null rows), not their product."""
    rng = np.random.default_rng(0)
    agent = ACLAgent(state="beliefs", explore_decisions=3000, seed=0)
    _run(agent, 5000, rng, learn=True, td=False)
    dims = {bin(k).count("1"): ctx.mix.dim for k, ctx in agent.contexts.items()}
    assert all(d == 5 * n for n, d in dims.items()), f"attended LDEs -> state size: {dims}"
    back = ACLAgent.load(agent.save(tmp_path / "acl.npz"))
    back.greedy = agent.greedy = True
    counts, acc = _run(back, 1000, rng, learn=False, td=False)
    assert acc >= 0.95, f"accuracy {acc:.3f}"
    assert counts["A"] == pytest.approx(1.0, abs=0.05), f"{counts} (A needs the gist only)"
    assert counts["B"] == pytest.approx(2.0, abs=0.1), f"{counts} (B needs one more look)"


def test_an_untrained_acl_does_not_already_stop_at_the_gist():
    rng = np.random.default_rng(1)
    fresh = ACLAgent(seed=1)
    fresh.greedy = True
    before, _ = _run(fresh, 300, rng, learn=False, td=False)
    assert before["A"] > 1.5, f"an untrained ACL should not already stop at the gist: {before}"


def test_a_stop_prior_makes_a_new_acl_consult_everything_then_learn_to_stop_early():
    rng = np.random.default_rng(1)
    fresh = ACLAgent(stop_prior=0.5, seed=1)
    fresh.greedy = True
    before, acc = _run(fresh, 200, rng, learn=False, td=False)
    assert before == {"A": 7.0, "B": 7.0}, f"a new ACL with a stop prior consults all: {before}"
    assert acc == 1.0, "all seven beliefs give the right action"
    agent = ACLAgent(stop_prior=0.5, explore_decisions=3000, seed=0)
    _run(agent, 3000, rng, learn=True, td=False)
    agent.greedy = True
    after, acc = _run(agent, 1000, rng, learn=False, td=False)
    assert after == {"A": 1.0, "B": 2.0} and acc == 1.0, f"after learning: {after}, {acc}"


def test_extra_sets_score_attended_sets_the_acl_never_visited():
    """Off-policy hindsight: without exploration the ACL visits few attended sets; with
    ``extra_sets`` random supersets of the gist get targets too."""
    seen = {}
    for extra in (0, 8):
        rng = np.random.default_rng(0)
        agent = ACLAgent(extra_sets=extra, epsilon_start=0.0, epsilon_end=0.0, stop_prior=0.5,
                         explore_decisions=100, seed=0)  # fmt: skip
        _run(agent, 100, rng, learn=True, td=False)
        seen[extra] = set(agent.contexts)
    assert seen[0] < seen[8], "the extra sets add to the visited ones"
    assert len(seen[0]) == 50 and len(seen[8]) == 64, {k: len(v) for k, v in seen.items()}


def test_balance_weighs_a_wrong_stop_by_how_rare_the_teachers_action_is(tmp_path):
    agent = ACLAgent(balance=True, penalty=100.0, seed=0)
    agent.teacher_counts = np.array([80.0, 10.0, 5.0, 4.0, 1.0])  # fast is the common action
    assert agent._penalty(0) == pytest.approx(100 / (5 * 0.8)), "a missed 'fast': 25"
    assert agent._penalty(4) == pytest.approx(100 / (5 * 0.01)), "a missed 'slow': 2000"
    mean = sum(agent._penalty(a) * c for a, c in enumerate(agent.teacher_counts)) / 100
    assert mean == pytest.approx(100.0), "the same mean penalty as without balance"
    assert ACLAgent(penalty=100.0)._penalty(4) == 100.0, "off by default"
    back = ACLAgent.load(agent.save(tmp_path / "acl.npz"))
    assert back.teacher_counts.tolist() == agent.teacher_counts.tolist()


def test_acl_save_load_restores_values(tmp_path):
    rng = np.random.default_rng(2)
    agent = ACLAgent(explore_decisions=500, seed=3)
    _run(agent, 800, rng, learn=True, td=False)
    path = agent.save(tmp_path / "acl.npz")
    back = ACLAgent.load(path)
    assert sorted(back.contexts) == sorted(agent.contexts)
    for _ in range(50):
        _, beliefs, _ = _situation(rng)
        att = rng.random(7) < 0.5
        att[0] = True
        f = product_of_beliefs(beliefs[att])
        assert np.array_equal(agent.values(att, f), back.values(att, f))
    c = Consultations(gist=0)
    c.consult(0, beliefs[0])
    assert [agent.act(_obs(c)) for _ in range(30)] == [back.act(_obs(c)) for _ in range(30)]


def test_acl_rejects_bad_configuration():
    with pytest.raises(ValueError, match="mode"):
        ACLAgent(mode="oracle")
    with pytest.raises(ValueError, match="state='concat'"):
        ACLAgent(state="concat")
    with pytest.raises(ValueError, match="stop_loss='soft'"):
        ACLAgent(stop_loss="soft")
    with pytest.raises(ValueError, match="7 numbers"):
        ACLAgent(costs=(-1.0, -2.0))


# -- in the env ------------------------------------------------------------------------------


def test_agents_follow_the_protocol():
    assert isinstance(LDEAgent(4), Agent)
    assert isinstance(ACLAgent(), Agent)


def _balanced_agreement(pred: list[int], truth: list[int]) -> float:
    pred, truth = np.asarray(pred), np.asarray(truth)
    recalls = [np.mean(pred[truth == a] == a) for a in np.unique(truth)]
    return float(np.mean(recalls))


def test_phase1_teaches_the_full_observer_the_advisors_actions():
    # the camera and phase 1 this was measured with: near/far row 9, single-step perturbations
    # only. With the recipe's row 2 the balanced agreement after 2000 steps is 0.62, with its
    # excursions as well 0.67 (measured; the recipe's full observer drives worse too, see
    # README "The paper's numbers")
    env = marl_attn.parallel_env("paper", phase=1, episode__laps=0, episode__max_motor_steps=5000,
                                 camera__near_far_row=9,
                                 phases__advisor_excursions__probability=0.0)  # fmt: skip
    obs, _ = env.reset(seed=0)
    dim = env.observation_space("full_observer").shape[0]
    fo = LDEAgent.for_agent("full_observer", dim, seed=0)
    noop = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
    pred, taught = [], []
    for step in range(2500):
        act = fo.act(obs["full_observer"])
        actions = {a: noop for a in env.agents}
        actions["full_observer"] = act
        nobs, rew, term, trunc, info = env.step(actions)
        i = info["full_observer"]
        if step >= 2000:  # judged on states after 2000 demonstrations, before learning them
            pred.append(int(np.argmax(act["belief"])))
            taught.append(i["advisor_action"])  # the advisor's choice, not a perturbation
        fo.learn(obs["full_observer"], act, rew["full_observer"], nobs["full_observer"],
                 term["full_observer"], trunc["full_observer"], i)  # fmt: skip
        obs = nobs
        if not env.agents:  # a perturbation can end an episode (off the road too long)
            obs, _ = env.reset()
    env.close()
    bal = _balanced_agreement(pred, taught)
    raw = float(np.mean(np.asarray(pred) == np.asarray(taught)))
    classes = len(np.unique(taught))
    assert bal >= 0.7, (
        f"balanced agreement {bal:.3f} (raw {raw:.3f}) with the advisor over {classes} of its "
        f"actions; chance is {1 / classes:.2f}"
    )


def test_acl_and_ldes_run_in_phase3_respecting_the_mask():
    env = marl_attn.parallel_env("paper", phase=3, episode__max_motor_steps=60)
    obs, _ = env.reset(seed=1)
    ldes = {
        a: LDEAgent.for_agent(a, env.observation_space(a).shape[0], seed=i)
        for i, a in enumerate(env.agents)
        if a != "acl"
    }
    acl = ACLAgent.for_scenario(env.scenario, explore_decisions=100, seed=0)
    steps = motor = 0
    while env.agents:
        actions = {a: ag.act(obs[a]) for a, ag in ldes.items()}
        actions["acl"] = acl.act(obs["acl"])
        assert obs["acl"]["action_mask"][actions["acl"]], "the ACL chose a masked action"
        nobs, rew, term, trunc, info = env.step(actions)
        for a, ag in ldes.items():
            ag.learn(obs[a], actions[a], rew[a], nobs[a], term[a], trunc[a], info[a])
        acl.learn(obs["acl"], actions["acl"], rew["acl"], nobs["acl"], term["acl"],
                  trunc["acl"], info["acl"])  # fmt: skip
        motor += info["acl"]["motor_step"]
        steps += 1
        obs = nobs
    env.close()
    assert motor == 60 or term["acl"], f"{motor} motor steps in {steps} decision steps"
    assert steps >= 2 * motor, f"every decision has the gist and an act: {steps} / {motor}"
    assert acl.decisions == motor and len(acl.contexts) >= 1


def test_every_hyperparameter_is_settable_from_the_scenario():
    import inspect

    from marl_attn.agents.learner import LearnerParams
    from marl_attn.scenario import ACLHyper, LearnerHyper

    lde_params = set(LearnerParams.names()) | {
        "demo_eta", "rl_eta", "learn_in_phase3", "ensemble_boost", "ensemble_contrast"
    }  # fmt: skip
    assert set(LearnerHyper.model_fields) == lde_params
    acl_params = set(inspect.signature(ACLAgent).parameters) - {"costs", "seed"}
    assert set(ACLHyper.model_fields) == acl_params


def test_default_agents_take_the_scenarios_learner_section():
    from marl_attn.agents.factory import default_agents
    from marl_attn.scenario import load_scenario

    sc = load_scenario(
        "paper",
        **{"learner.vision.sigma0": 0.03, "learner.ir.k_max": 50, "learner.acl.mode": "td"},
    )
    agents = default_agents(sc, seed=4)
    # 300: the bundled recipe's learner.vision.k_max (the agents' own default is 120)
    assert agents["lde_mn"].learner.p.sigma0 == 0.03 and agents["lde_rf"].learner.p.k_max == 300
    assert agents["lde_ir"].learner.p.k_max == 50 and agents["lde_ir"].learner.dim == 8
    assert agents["full_observer"].learner.dim == 32 and agents["acl"].mode == "td"
    assert agents["acl"].costs.tolist() == [-1.5, -2.0, -2.0, -1.5, -2.0, -2.0, -0.5]


def _stop_values(agent: ACLAgent, n: int, rng) -> list[float]:
    """n decisions that stop at the gist (MN), whose action the teacher (the product of all
    seven) overrules 5% of the time at the same MN belief; the stop's value after each."""
    mn = _onehotish(0, 0.9)
    att = np.zeros(7, dtype=bool)
    att[0] = True
    out = []
    for _ in range(n):
        beliefs = np.stack([mn] + [_onehotish(1 if rng.random() < 0.05 else 0, 0.6)] * 6)
        c = Consultations(gist=0)
        c.consult(0, mn)
        agent.learn(_obs(c), 7, 0.0, _obs(c), False, False,
                    {"motor_step": True, "lde_beliefs": beliefs})  # fmt: skip
        out.append(float(agent.values(att, mn)[7]))
    return out


def test_calibrate_makes_a_rare_miss_weigh_as_often_as_it_happens(tmp_path):
    rng = np.random.default_rng(0)
    plain, calibrated = ACLAgent(seed=0), ACLAgent(seed=0)
    _stop_values(plain, 500, np.random.default_rng(1))
    _stop_values(calibrated, 500, np.random.default_rng(1))
    calibrated.calibrate()
    a = np.array(_stop_values(plain, 3000, rng))[1000:]
    b = np.array(_stop_values(calibrated, 3000, np.random.default_rng(0)))[1000:]
    # the stop's true value: -100 x 5% = -5; consulting one more LDE costs about 2
    assert abs(b.mean() + 5) < 1.0, f"calibrated stop value {b.mean():.2f}, expected -5"
    assert b.std() < a.std() / 2.5, f"calibrated std {b.std():.2f} against {a.std():.2f}"
    # with q 1e-4, after a run without a miss the stop looks cheaper than a consult (-2)
    assert a.max() > -2, f"with q 1e-4 the stop's value reached only {a.max():.2f}"
    assert b.max() < -4, f"calibrated it reached {b.max():.2f}"
    back = ACLAgent.load(calibrated.save(tmp_path / "acl.npz"))
    assert back.calibrating and {c.q for ctx in back.contexts.values() for c in ctx.q} == {1e-6}


@pytest.mark.parametrize("tilt, sure", [(6.5, False), (300.0, True)])
def test_a_gap_stop_loss_charges_a_mismatch_by_how_sure_the_seven_beliefs_are(tilt, sure):
    """MN says action 0; one other LDE tilts the seven-belief product to action 1, barely
    (tilt 6.5: about 52 to 48) or firmly. A stop at MN is always a miss; the gap loss
    charges it the product's probability gap instead."""
    mn = np.array([0.6, 0.1, 0.1, 0.1, 0.1])
    other = np.array([1.0, tilt, 1.0, 1.0, 1.0])
    beliefs = np.stack([mn, other / other.sum()] + [np.full(5, 0.2)] * 5)
    p = product_of_beliefs(beliefs)
    assert int(np.argmax(p)) == 1 and (p[1] > 0.95) == sure
    att = np.zeros(7, dtype=bool)
    att[0] = True
    stops = {}
    for loss in ("miss", "gap"):
        agent = ACLAgent(stop_loss=loss, seed=0)
        for _ in range(400):
            c = Consultations(gist=0)
            c.consult(0, mn)
            agent.learn(_obs(c), 7, 0.0, _obs(c), False, False,
                        {"motor_step": True, "lde_beliefs": beliefs})  # fmt: skip
        stops[loss] = float(agent.values(att, mn)[7])
    assert stops["miss"] == pytest.approx(-100.0, abs=2.0), stops
    assert stops["gap"] == pytest.approx(-100.0 * (p[1] - p[0]), abs=2.0), (stops, p)
    if not sure:
        assert stops["gap"] > -10, "a hesitant teacher's mismatch costs less than 10"


MN_SAYS_0 = np.array([0.6, 0.1, 0.1, 0.1, 0.1])
LN_SAYS_1 = np.array([0.02, 0.9, 0.02, 0.04, 0.02])
_MN = np.eye(7, dtype=bool)[0]
_LN = np.eye(7, dtype=bool)[1]


def _mn_or_ln_lessons(stop_loss: str, label) -> tuple[ACLAgent, float, float]:
    """400 decisions on beliefs where MN says action 0 and the seven-belief product (LN's
    1) wins; half of them go on from MN to LN before stopping. Returns the ACL and its stop
    values at MN and at MN and LN."""
    mn, ln = MN_SAYS_0, LN_SAYS_1
    beliefs = np.stack([mn, ln] + [np.full(5, 0.2)] * 5)
    assert int(np.argmax(product_of_beliefs(beliefs))) == 1
    agent = ACLAgent(stop_loss=stop_loss, seed=0)
    info = {"motor_step": True, "lde_beliefs": beliefs, "advisor_action": label}
    for k in range(400):
        c = Consultations(gist=0)
        c.consult(0, mn)
        if k % 2:  # half the decisions go on to LN before stopping
            obs = _obs(c)
            c.consult(1, ln)
            agent.learn(obs, 1, -2.0, _obs(c), False, False, {"motor_step": False})
        agent.learn(_obs(c), 8, 0.0, _obs(c), False, False, info)
    stop_mn = float(agent.values(_MN, mn)[7])
    stop_both = float(agent.values(_MN | _LN, product_of_beliefs(np.stack([mn, ln])))[7])
    return agent, stop_mn, stop_both



@pytest.mark.parametrize(
    "label, expected",
    [(0, 0.0), (1, -100.0), (3, -100.0), (None, -100.0)],
)
def test_an_either_stop_loss_does_not_charge_a_stop_that_does_what_the_advisor_said(
    label, expected
):  # fmt: skip
    """MN says action 0, the seven-belief product action 1. A stop at MN misses the product;
    with ``stop_loss="either"`` it is right when the advisor's label was 0 (the product was
    the one wrong), and charged when the label was the product's action, a third action, or
    missing (as ``miss``). A stop at MN and LN, where the product's action 1 wins, is right
    whatever the label."""
    agent, stop_mn, stop_both = _mn_or_ln_lessons("either", label)
    assert stop_mn == pytest.approx(expected, abs=2.0), (label, stop_mn)
    assert stop_both == pytest.approx(0.0, abs=2.0), (label, stop_both)
    # consulting LN from MN costs 2 and then stops right: worth it only where MN is charged
    assert float(agent.values(_MN, MN_SAYS_0)[1]) == pytest.approx(-2.0, abs=2.0)


@pytest.mark.parametrize(
    "label, expected",
    [(1, -100.0), (0, 0.0), (3, 0.0), (None, -100.0)],
)
def test_a_fixable_stop_loss_charges_only_the_misses_the_product_would_have_got_right(
    label, expected
):  # fmt: skip
    """MN says action 0, the seven-belief product action 1. With ``stop_loss="fixable"`` a
    stop at MN is charged only when the product's action was the advisor's label (1):
    consulting all seven would have fixed it. Where the label was MN's own action (0) or a
    third action (3, where ``either`` charges it) the product was wrong too, and the stop is
    not charged; without a label it is charged as ``miss``. A stop at MN and LN, on the
    product's action, is right whatever the label."""
    agent, stop_mn, stop_both = _mn_or_ln_lessons("fixable", label)
    assert stop_mn == pytest.approx(expected, abs=2.0), (label, stop_mn)
    assert stop_both == pytest.approx(0.0, abs=2.0), (label, stop_both)
    # the greedy ACL at MN consults on (at most -2, then a free stop) only where MN is charged
    agent.greedy = True
    c = Consultations(gist=0)
    c.consult(0, MN_SAYS_0)
    assert (agent.act(_obs(c)) < 7) == (expected < 0), (label, agent.values(_MN, MN_SAYS_0))


def test_a_budget_of_consultations_ends_every_decision_at_it_and_values_the_last_look_so():
    """MN, LN and RN say action 0, MF says 1 strongly enough to carry the seven-belief
    product: a stop without MF misses. With ``max_consultations=3`` no decision consults more
    than three LDEs (the gist MN included), at three the greedy ACL stops even where its
    stop's value is far below its consultations', and the targets know it: from MN and LN,
    consulting RN leads to a set that can only stop and miss (towards -2 - 100), consulting MF
    to one that stops right (about -1.5). Without a budget, consulting RN would be worth
    about -2 - 1.5 (MF next)."""
    sure0 = np.array([0.4, 0.15, 0.15, 0.15, 0.15])
    mf = np.array([0.01, 0.96, 0.01, 0.01, 0.01])
    beliefs = np.stack([sure0, sure0, sure0, mf] + [np.full(5, 0.2)] * 3)
    assert int(np.argmax(product_of_beliefs(beliefs))) == 1
    values = {}
    for cap in (3, None):
        agent = ACLAgent(max_consultations=cap, explore_decisions=600, seed=0)
        counts = _calibration_steps(agent, lambda k: beliefs, 1500)
        mn_ln = np.zeros(7, dtype=bool)
        mn_ln[:2] = True
        values[cap] = agent.values(mn_ln, product_of_beliefs(beliefs[:2]))
        if cap == 3:
            assert max(counts) == 3, np.bincount(counts)
            agent.greedy = True
            c = Consultations(gist=0)
            for i in (0, 1, 2):
                c.consult(i, beliefs[i])
            att = c.attended.astype(bool)
            stop = agent.values(att, product_of_beliefs(beliefs[:3]))
            assert stop[7] < -50 and stop[3] > stop[7], stop  # a consultation looks better
            assert agent.act(_obs(c)) >= 7  # but the budget is spent
        else:
            assert max(counts) == 7
    assert values[3][2] < -50.0, values[3]  # (on its way to -102: the 3-set's stop is learned)
    assert values[3][3] == pytest.approx(-1.5, abs=1.0), values[3]
    assert values[None][2] == pytest.approx(-3.5, abs=1.5), values[None]


def _calibration_steps(agent: ACLAgent, beliefs_of, n: int) -> list[int]:
    """n decisions from MN on the beliefs ``beliefs_of(k)``, learned as in the env; returns
    each decision's consultations."""
    counts = []
    for k in range(n):
        beliefs = beliefs_of(k)
        c = Consultations(gist=0)
        c.consult(0, beliefs[0])
        while True:
            obs = _obs(c)
            a = agent.act(obs)
            if a >= 7:
                agent.learn(obs, a, 0.0, obs, False, False,
                            {"motor_step": True, "lde_beliefs": beliefs})  # fmt: skip
                break
            c.consult(a, beliefs[a])
            agent.learn(obs, a, float(agent.costs[a]), _obs(c), False, False,
                        {"motor_step": False})  # fmt: skip
        counts.append(c.count)
    return counts


def test_relearning_forgets_the_values_of_older_ldes_and_learns_them_from_the_calibration(
    tmp_path,
):  # fmt: skip
    """Before the calibration MN was wrong (its action 0, the product's 1): a stop at MN
    learned about -100. In the calibration MN agrees with the product, but the calibrated
    values forget slowly (process noise 1e-6) and after 60 motor steps a stop at MN is still
    far below 0. With ``relearn_passes=3`` the ACL keeps the 60 steps and ``relearn()``
    learns from nothing on them: the stop at MN is worth about 0 and the greedy ACL stops
    there. The records survive save and load, and relearning after a load gives the same
    values."""
    sure0 = np.array([0.4, 0.15, 0.15, 0.15, 0.15])
    mf1 = np.array([0.01, 0.96, 0.01, 0.01, 0.01])
    before = np.stack([sure0, sure0, sure0, mf1] + [np.full(5, 0.2)] * 3)
    after = np.stack([sure0] * 7)
    assert int(np.argmax(product_of_beliefs(before))) == 1
    mn = np.zeros(7, dtype=bool)
    mn[0] = True
    stops = {}
    for passes in (0, 3):
        agent = ACLAgent(relearn_passes=passes, explore_decisions=300, seed=0)
        _calibration_steps(agent, lambda k: before, 600)
        assert float(agent.values(mn, sure0)[7]) < -80.0
        agent.calibrate()
        _calibration_steps(agent, lambda k: after, 60)
        assert len(agent._records) == (60 if passes else 0)
        if passes:
            agent.save(tmp_path / "acl.npz")
            again = ACLAgent.load(tmp_path / "acl.npz")
            assert len(again._records) == 60
            assert again.relearn() == 180
        assert agent.relearn() == 60 * passes
        stops[passes] = float(agent.values(mn, sure0)[7])
        agent.greedy = True
        c = Consultations(gist=0)
        c.consult(0, sure0)
        stopped = agent.act(_obs(c)) >= 7
        assert stopped == bool(passes), (passes, agent.values(mn, sure0))
        if passes:
            assert not agent._records  # used once
            np.testing.assert_allclose(again.values(mn, sure0), agent.values(mn, sure0))
    assert stops[0] < -30.0, stops
    assert stops[3] == pytest.approx(0.0, abs=1.0), stops
    with pytest.raises(ValueError, match="relearn_passes must be 0 \\(off\\) or more, got -1"):
        ACLAgent(relearn_passes=-1)


def test_a_budget_must_lie_between_one_and_seven_and_hold_the_gist():
    with pytest.raises(ValueError, match="max_consultations must be 1 to 7 LDEs a decision .*got 0"
                       ):  # fmt: skip
        ACLAgent(max_consultations=0)
    with pytest.raises(marl_attn.scenario.ScenarioError,
                       match="max_consultations 1 is below the gist's 2 consultations "
                       r"\(lde_mn, lde_ir\); raise it or shorten perception.gist"):  # fmt: skip
        marl_attn.scenario.load_scenario("paper", **{
            "learner.acl.max_consultations": 1, "perception.gist": ["lde_mn", "lde_ir"]})


def test_the_stop_loss_must_be_one_of_four():
    with pytest.raises(ValueError, match="stop_loss 'miss', 'gap', 'either' or 'fixable'; got "
                       ".*stop_loss='advisor'"):  # fmt: skip
        ACLAgent(stop_loss="advisor")


def _stop_values_after_an_episode_of_misses(agent: ACLAgent, end: str, held: list) -> tuple:
    """30 motor steps with MN saying action 0, then 10 with MN saying action 1; every step a
    stop at MN that misses the seven-belief product's action 2. The last step's info says how
    the episode ended; ``held`` gets the number of contexts learned just before that step.
    Returns the stop's value at the two MN beliefs."""
    far, near = _onehotish(0, 0.6), _onehotish(1, 0.6)
    others = [_onehotish(2, 0.9)] * 6
    att = np.zeros(7, dtype=bool)
    att[0] = True
    steps = [far] * 30 + [near] * 10
    for k, mn in enumerate(steps):
        c = Consultations(gist=0)
        c.consult(0, mn)
        last = k == len(steps) - 1
        if last:
            held.append(len(agent.contexts))
        info = {"motor_step": True, "lde_beliefs": np.stack([mn] + others),
                "end": end if last else ""}  # fmt: skip
        agent.learn(_obs(c), 7, 0.0, _obs(c), last, False, info)
    return float(agent.values(att, far)[7]), float(agent.values(att, near)[7])


def test_calibration_weighs_the_misses_before_a_failure_by_the_failure_weight(tmp_path):
    kw = {"penalty": 100.0, "calibration_penalty": 20.0, "calibration_failure_weight": 5.0,
          "calibration_failure_horizon": 10, "seed": 0}  # fmt: skip
    values, held = {}, []
    for end in ("off_road", "laps"):
        agent = ACLAgent(**kw)
        agent.calibrate()
        assert agent.penalty == 20.0
        values[end] = _stop_values_after_an_episode_of_misses(agent, end, held)
    # the lessons wait for the episode's end: nothing was learned before its last step
    assert held == [0, 0]
    far, near = values["off_road"]
    assert far == pytest.approx(-20.0, abs=2.0), values
    assert near == pytest.approx(-100.0, abs=5.0), "the 10 steps before leaving the road x5"
    assert values["laps"] == pytest.approx((-20.0, -20.0), abs=2.0), "a full drive: x1"
    assert ACLAgent.load(agent.save(tmp_path / "acl.npz")).penalty == 20.0
    # not calibrating, the ACL learns at once at its own penalty
    agent, held = ACLAgent(**kw), []
    assert _stop_values_after_an_episode_of_misses(agent, "off_road", held) == pytest.approx(
        (-100.0, -100.0), abs=5.0
    )
    assert held[0] >= 1
    with pytest.raises(ValueError, match="calibration_failure_weight must be at least 1"):
        ACLAgent(calibration_failure_weight=0.5)


def test_the_stop_losses_by_kind():
    from marl_attn.agents.stop_loss import STOP_LOSSES, stop_loss

    all7 = np.array([0.1, 0.6, 0.2, 0.05, 0.05])  # the teacher: action 1
    got = {k: [stop_loss(k, a, 1, all7, label) for a, label in ((1, None), (2, None), (2, 2),
                                                                 (0, 2))]
           for k in STOP_LOSSES}  # fmt: skip
    assert got["miss"] == [0.0, 1.0, 1.0, 1.0]
    assert np.allclose(got["gap"], [0.0, 0.4, 0.4, 0.5])
    assert got["either"] == [0.0, 1.0, 0.0, 1.0], "the advisor's action is not charged"
    assert got["fixable"] == [0.0, 1.0, 0.0, 0.0], "the product missed the label: no charge"
