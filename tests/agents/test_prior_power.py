"""The ACL's product divided by the advisor's label prior (``learner.acl.prior_power``)."""

from __future__ import annotations

import numpy as np
import pytest

import marl_attn
from marl_attn.agents.acl import ACLAgent
from marl_attn.agents.acl_products import LessonProducts
from marl_attn.env.fusion import Consultations, product_of_beliefs
from marl_attn.env.task import LDES
from marl_attn.scenario import ScenarioError, load_scenario
from marl_attn.training import evaluation
from marl_attn.training.baselines import FixedConsultations, RandomConsultations, plain_product

# fast (0) a little over right (2) in each belief: two such beliefs say fast, 0.6 against 0.4
LEANS_FAST = np.array([0.55, 0.0, 0.45, 0.0, 0.0])


def _obs(c: Consultations) -> dict:
    return {"observation": c.beliefs.copy(), "attended": c.attended.copy(), "action_mask": c.mask()}


def _motor_info(label) -> dict:
    beliefs = np.tile(LEANS_FAST, (7, 1))
    return {"motor_step": True, "lde_beliefs": beliefs, "advisor_action": label}


def test_the_product_divided_by_the_prior_to_a_power():
    beliefs = [[0.6, 0.4, 0.0, 0.0, 0.0]] * 2  # product 0.36 : 0.16
    prior = [0.8, 0.2, 0.0, 0.0, 0.0]
    assert product_of_beliefs(beliefs)[:2] == pytest.approx([0.36 / 0.52, 0.16 / 0.52])
    # / prior^1: 0.45 : 0.8
    assert product_of_beliefs(beliefs, prior=prior, power=1.0)[:2] == pytest.approx(
        [0.45 / 1.25, 0.8 / 1.25], abs=1e-5
    )
    # / prior^0.5: 0.36 / 0.894 : 0.16 / 0.447 = 0.402 : 0.358
    half = product_of_beliefs(beliefs, prior=prior, power=0.5)
    assert half[0] / half[1] == pytest.approx((0.36 / 0.8**0.5) / (0.16 / 0.2**0.5))
    assert np.array_equal(product_of_beliefs(beliefs, prior=prior), product_of_beliefs(beliefs))
    # no beliefs: uniform, with or without a prior (no prior counted to divide)
    for none in ([], np.zeros((0, 5))):
        assert product_of_beliefs(none, prior=prior, power=1.0).tolist() == [0.2] * 5


def test_the_acl_counts_the_advisors_labels_on_motor_steps_only():
    acl = ACLAgent(prior_power=0.5, seed=0)
    c = Consultations(gist=0)
    obs = _obs(c)
    acl.learn(obs, 0, -1.5, obs, False, False, {"motor_step": False, "advisor_action": 2})
    for label in [0] * 7 + [2]:
        acl.learn(obs, 7, 0.0, obs, False, False, _motor_info(label))
    acl.learn(obs, 7, 0.0, obs, False, False, _motor_info(None))
    # one pseudo-count each: fast 1 + 7, right 1 + 1 (the consultation's label is not counted)
    assert acl.label_counts.tolist() == [8.0, 1.0, 2.0, 1.0, 1.0]
    assert acl.label_prior() == pytest.approx(np.array([8, 1, 2, 1, 1]) / 13)
    assert ACLAgent().label_prior() is None, "off by default"


def test_a_prior_power_turns_a_stop_on_two_fast_leaning_beliefs_to_the_rarer_action(tmp_path):
    """MN and IR each lean fast 0.55 : right 0.45, the advisor said fast 8 times of 10: the
    plain product says fast (0.60 : 0.40); divided by the prior^0.5 (0.8 : 0.1) it says right
    (0.60 / 0.89 : 0.40 / 0.32). With a budget of two the gist's stop is forced."""
    beliefs = np.tile(LEANS_FAST, (7, 1))
    actions = {}
    for power in (0.0, 0.5):
        acl = ACLAgent(prior_power=power, max_consultations=2, seed=0)
        acl.label_counts = np.array([8.0, 1.0, 1.0, 0.0, 0.0]) + 1e-9
        c = Consultations(gist=(0, 6))
        c.consult(0, beliefs[0])
        c.consult(6, beliefs[6])
        actions[power] = acl.act(_obs(c))
        if power:
            back = ACLAgent.load(acl.save(tmp_path / "acl.npz"))
            assert back.label_counts.tolist() == acl.label_counts.tolist()
            assert back.act(_obs(c)) == actions[power]
    assert actions == {0.0: 7 + 0, 0.5: 7 + 2}, actions


def test_the_hindsight_teacher_is_the_corrected_product_of_all_seven():
    """Seven beliefs leaning fast 0.55 : 0.45 multiply to fast 0.80; divided by the prior
    (fast 0.9) to the power 3 the teacher says right."""
    for power, teacher in ((0.0, 0), (3.0, 2)):
        acl = ACLAgent(prior_power=power, seed=0)
        acl.label_counts = np.array([90.0, 1.0, 7.0, 1.0, 1.0])
        before = acl.teacher_counts.copy()
        c = Consultations(gist=0)
        c.consult(0, LEANS_FAST)
        acl._trace = [c.attended.astype(bool)]
        acl.learn(_obs(c), 7, 0.0, _obs(c), False, False, _motor_info(None))
        assert np.flatnonzero(acl.teacher_counts - before).tolist() == [teacher], power


def test_a_prior_power_outside_0_to_7_is_an_error():
    with pytest.raises(ValueError, match="prior_power must lie in \\[0, 7\\], got -0.5"):
        ACLAgent(prior_power=-0.5)
    with pytest.raises(ScenarioError, match="learner.acl.prior_power"):
        load_scenario("paper", **{"learner.acl.prior_power": 8})


def test_the_attention_baselines_act_on_the_fusion_they_are_given():
    acl = ACLAgent(prior_power=0.5, seed=0)
    acl.label_counts = np.array([8.0, 1.0, 1.0, 0.0, 0.0]) + 1e-9
    c = Consultations(gist=0)
    for i in (0, 3, 6):
        c.consult(i, LEANS_FAST)
    fixed = FixedConsultations(("lde_mn", "lde_mf", "lde_ir"))
    assert fixed.act(_obs(c)) == 7 + 0, "the plain product: fast"
    fixed = FixedConsultations(("lde_mn", "lde_mf", "lde_ir"), fusion=acl.product)
    # 0.55^3 / 0.89 : 0.45^3 / 0.32 = 0.19 : 0.29: right
    assert fixed.act(_obs(c)) == 7 + 2
    rnd = RandomConsultations(0.0, seed=0, fusion=acl.product)
    assert rnd.act(_obs(c)) == 7 + 2


class _Flat:
    def act(self, observation, info=None):
        return {"belief": np.full(5, 0.2, np.float32), "expertness": np.ones(1, np.float32)}


def test_evaluation_gives_the_attention_baselines_the_acls_fusion(monkeypatch):
    made = []

    class Recording(FixedConsultations):
        def __init__(self, ldes, fusion=plain_product):
            made.append(fusion)
            super().__init__(ldes, fusion)

    monkeypatch.setattr(evaluation, "FixedConsultations", Recording)
    env = marl_attn.parallel_env("paper", phase=3, episode__max_motor_steps=3)
    ldes = {a: _Flat() for a in (*LDES, "full_observer")}
    acl = ACLAgent(prior_power=0.5, seed=0)
    evaluation.evaluate(env, {**ldes, "acl": acl}, 0, 1, policies=("fixed_attention",))
    assert made == [acl.product]
    other = FixedConsultations(LDES)  # an ACL of the user's own: the plain product
    evaluation.evaluate(env, {**ldes, "acl": other}, 0, 1, policies=("fixed_attention",))
    assert made[1] is plain_product
    env.close()


def test_count_scaling_divides_a_product_of_k_beliefs_by_the_prior_k_minus_1_sixths():
    """With prior_scaling "count" all seven beliefs are divided by prior^power, two by
    prior^(power / 6), one belief not at all; "fixed" divides each by prior^power."""
    prior = np.array([0.8, 0.05, 0.05, 0.05, 0.05])
    for k, share in ((1, 0.0), (2, 1 / 6), (7, 1.0)):
        rows = np.tile(LEANS_FAST, (k, 1))
        for scaling, power in (("count", 3.0 * share), ("fixed", 3.0)):
            acl = ACLAgent(prior_power=3.0, prior_scaling=scaling, seed=0)
            acl.label_counts = prior * 100
            expected = product_of_beliefs(rows, prior=prior, power=power)
            assert acl.product(rows) == pytest.approx(expected), (k, scaling)
    with pytest.raises(
        ValueError, match="prior_scaling must be 'fixed', 'count' or 'from_two', got 'k'"
    ):
        ACLAgent(prior_scaling="k")


def test_from_two_scaling_leaves_a_single_belief_as_it_is_and_divides_two_or_more():
    """With prior_scaling "from_two" one belief (the gist alone) is not divided, and a product
    of two or more beliefs is divided by prior^power, as with "fixed"."""
    prior = np.array([0.8, 0.05, 0.05, 0.05, 0.05])
    for k in (1, 2, 3, 7):
        rows = np.tile(LEANS_FAST, (k, 1))
        acl = ACLAgent(prior_power=0.5, prior_scaling="from_two", seed=0)
        acl.label_counts = prior * 100
        expected = product_of_beliefs(rows, prior=prior, power=0.0 if k == 1 else 0.5)
        assert acl.product(rows) == pytest.approx(expected), k
        # the lesson's products give the same numbers
        att = np.zeros(7, dtype=bool)
        att[:k] = True
        beliefs = np.tile(LEANS_FAST, (7, 1))
        assert LessonProducts(acl, beliefs).of(att) == pytest.approx(expected), k
    one = ACLAgent(prior_power=0.5, prior_scaling="from_two", seed=0)
    one.label_counts = prior * 100
    single = one.product(LEANS_FAST[None, :])
    assert single == pytest.approx(LEANS_FAST, abs=1e-5)  # the belief itself (floored)
    fixed = ACLAgent(prior_power=0.5, prior_scaling="fixed", seed=0)
    fixed.label_counts = prior * 100
    assert fixed.product(LEANS_FAST[None, :])[0] < 0.5  # "fixed" divides one belief too
    # divided, "fast" (0.8 of the labels) loses share against the plain belief
    assert one.product(np.tile(LEANS_FAST, (2, 1)))[0] < product_of_beliefs(
        np.tile(LEANS_FAST, (2, 1))
    )[0]


def test_a_prior_power_without_the_advisors_phase_3_labels_is_an_error():
    with pytest.raises(ScenarioError, match=r"prior_power 0.5 needs the advisor's labels in "
                       r"phase 3 \(phases.advisor_labels: \[3\]\)"):  # fmt: skip
        load_scenario("paper", **{"learner.acl.prior_power": 0.5, "phases.advisor_labels": []})
    ok = load_scenario("paper", **{"learner.acl.prior_power": 0.5})
    assert ok.learner.acl.prior_power == 0.5


def test_the_report_names_the_from_two_scaling_and_a_bad_scaling_is_one_line():
    from marl_attn.training.main_job import departures

    lines = " ".join(departures(load_scenario("paper", **{
        "learner.acl.prior_power": 0.5, "learner.acl.prior_scaling": "from_two"})))  # fmt: skip
    assert "to the power 0.5 (learner.acl.prior_power; a single belief not divided, " \
        "prior_scaling: from_two)" in lines
    with pytest.raises(ScenarioError, match="learner.acl.prior_scaling") as e:
        load_scenario("paper", **{"learner.acl.prior_scaling": "twice"})
    assert "\n" not in str(e.value)
