"""What a learner keeps between changes of its state (column sums, prior, expertness factors,
the last input's belief; the mixture's log masses, last distances and log densities) never
outlives a change: a learner that keeps it learns and answers bit for bit as one that forgets
it before every read."""

import numpy as np
import pytest

from marl_attn.agents.lde import LDEAgent
from marl_attn.agents.learner import BayesianPartitionLearner
from marl_attn.agents.mixture import Mixture


class ForgetfulMixture(Mixture):
    def _kept(self, x):
        self._changed()
        return super()._kept(x)

    def log_density(self, x, d2=None):
        self._changed()
        return super().log_density(x, d2)

    def responsibilities(self, x, logd=None):
        self._changed()
        return super().responsibilities(x, logd)


class Forgetful(BayesianPartitionLearner):
    """Keeps nothing: every read computes from the state."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.mix.__class__ = ForgetfulMixture

    def _log_belief(self, logd):
        self.changed()
        return super()._log_belief(logd)

    def _expertness(self, h):
        self.changed()
        return super()._expertness(h)

    def belief_expertness(self, x):
        self.changed()
        return super().belief_expertness(x)


def _state(lr):
    n = lr.mix.n
    return [lr.mix.mu[:n], lr.mix.var[:n], lr.mix.sp[:n], lr.W[:n], lr.N, lr.rsum[:n],
            lr.critic.w, np.array([n, lr.mix.created, lr.mix.pruned])]  # fmt: skip


def _same(a, b, what):
    for u, v in zip(_state(a), _state(b), strict=True):
        np.testing.assert_array_equal(u, v, err_msg=what)


def _drive(kept, forgetful, rng, steps):
    """The same random mix of every kind of learning step and of reads at points asked
    before (so a kept answer that outlived a change would be returned)."""
    probes = [rng.random(4) for _ in range(3)]
    kinds = set()
    for t in range(steps):
        x = probes[t % 3] if rng.random() < 0.5 else rng.random(4)
        a, r, xn = int(rng.integers(5)), -float(rng.random()), rng.random(4)
        kind = int(rng.integers(5))
        kinds.add(kind)
        for lr in (kept, forgetful):
            lr.belief_expertness(x)
            if kind == 0:
                lr.update(x, a, r, xn, bool(t % 17 == 0))
            elif kind == 1:
                lr.update(x, a, r, xn, False, demonstrated=True)
            elif kind == 2:
                lr.imitate(x, a, u=0.4, against=[0.5, 0.0, 0.9, 0.2, 0.0])
            elif kind == 3:
                lr.imitate(x, a)
            else:
                lr.add_rewards(lr.responsibilities(x), r)
        for p in (x, *probes):
            (bk, ek), (bf, ef) = kept.belief_expertness(p), forgetful.belief_expertness(p)
            np.testing.assert_array_equal(bk, bf, err_msg=f"belief at step {t}")
            assert ek == ef, f"expertness at step {t}: {ek} != {ef}"
        _same(kept, forgetful, f"state after step {t} (kind {kind})")
    assert kinds == set(range(5))


@pytest.mark.parametrize("prior", ["tempered", "evidence", "uniform"])
def test_keeping_changes_no_number(prior):
    kw = dict(sigma0=0.1, k_max=40, prior=prior)
    kept, forgetful = BayesianPartitionLearner(4, 5, **kw), Forgetful(4, 5, **kw)
    _drive(kept, forgetful, np.random.default_rng(1), 400)
    assert kept.mix.n == 40, "the mixture never filled: the split test was not reached at cap"


def test_pruning_and_loading_forget_what_was_kept(tmp_path):
    kw = dict(sigma0=0.1, prune=True, prune_age=5.0, prune_mass=3.0, prune_keep=4)
    kept, forgetful = BayesianPartitionLearner(4, 5, **kw), Forgetful(4, 5, **kw)
    _drive(kept, forgetful, np.random.default_rng(2), 300)
    assert kept.mix.pruned > 0, "no component was pruned: the test saw no prune"
    x = np.random.default_rng(3).random(4)
    before = kept.belief_expertness(x)
    kept.save(tmp_path / "lr.npz")
    other = BayesianPartitionLearner(4, 5, sigma0=0.1)
    other.belief_expertness(x)  # kept by another learner, which a load must not hand on
    loaded = other.load(tmp_path / "lr.npz")
    after = loaded.belief_expertness(x)
    np.testing.assert_array_equal(after[0], before[0])
    assert after[1] == before[1]


def test_the_same_input_gives_the_same_numbers_and_the_caller_its_own_array():
    rng = np.random.default_rng(4)
    lr = BayesianPartitionLearner(4, 5, sigma0=0.1)
    for _ in range(50):
        lr.update(rng.random(4), int(rng.integers(5)), -float(rng.random()), rng.random(4), False)
    x = rng.random(4)
    b1, e1 = lr.belief_expertness(x)
    keep = b1.copy()
    b1[:] = 0.0  # the caller's array is its own
    b2, e2 = lr.belief_expertness(x.copy())
    np.testing.assert_array_equal(b2, keep)
    assert e2 == e1 and b2.sum() == pytest.approx(1.0)
    y = x.copy()
    y[0] = np.nextafter(y[0], 2.0)  # the next double is another input, asked afresh
    fresh = Forgetful(4, 5, sigma0=0.1)
    for attr in ("W", "N", "rsum"):
        getattr(fresh, attr)[:] = getattr(lr, attr)
    fresh.mix.set_state(lr.mix.state())
    (by, ey), (fy, fey) = lr.belief_expertness(y), fresh.belief_expertness(y)
    np.testing.assert_array_equal(by, fy)
    assert ey == fey


def test_an_lde_learning_with_the_ensemble_answers_as_one_that_keeps_nothing():
    kept = LDEAgent.for_agent("lde_mf", 4, seed=0)
    forgetful = LDEAgent.for_agent("lde_mf", 4, seed=0)
    p = forgetful.learner.p.__dict__
    forgetful.learner = Forgetful(4, 5, seed=0, **p)
    rng = np.random.default_rng(5)
    beliefs = np.full((7, 5), 0.1, dtype=np.float32)
    beliefs[:, 0] = 0.6
    for t in range(200):
        x, xn = rng.random(4).astype(np.float32), rng.random(4).astype(np.float32)
        r = -float(rng.random())
        info = {"motor_step": True, "motor_action": int(rng.integers(5)),
                "advisor_action": 2, "chosen_by": ["advisor", "acl"][t % 2], "phase": 3,
                "lde_beliefs": beliefs}  # fmt: skip
        for agent in (kept, forgetful):
            out = agent.act(x)
            agent.act(x)  # asked again (a second consultation)
            agent.learn(x, out, r, xn, False, False, info)
        a, b = kept.act(x), forgetful.act(x)
        np.testing.assert_array_equal(a["belief"], b["belief"])
        np.testing.assert_array_equal(a["expertness"], b["expertness"])
        _same(kept.learner, forgetful.learner, f"step {t}")
    assert kept.learner.belief(x)[2] > 0.4, "the advisor's action was not learned"


def test_a_mixture_given_another_state_forgets_what_it_kept():
    rng = np.random.default_rng(6)
    a, b = Mixture(3, sigma0=0.2), Mixture(3, sigma0=0.2)
    for m in (a, b):
        for _ in range(30):
            x = rng.random(3)
            _, d2 = m.maybe_add(x)
            m.update(x, m.responsibilities(x, m.log_density(x, d2)))
    x = rng.random(3)
    mine = a.log_density(x).copy(), a.responsibilities(x)  # kept by a
    a.set_state(b.state())
    np.testing.assert_array_equal(a.log_density(x), b.log_density(x))
    np.testing.assert_array_equal(a.responsibilities(x), b.responsibilities(x))
    assert not np.array_equal(mine[0], b.log_density(x))
    with pytest.raises(ValueError, match="read-only"):
        a.log_density(x)[0] = 0.0  # what is kept cannot be changed by a caller


def test_the_product_the_seven_ldes_learn_from_is_the_product_of_the_beliefs_given():
    from marl_attn.agents.lde import _product
    from marl_attn.env.fusion import product_of_beliefs

    rng = np.random.default_rng(7)
    a = rng.random((7, 5)).astype(np.float32)
    b = a.copy()
    b[3, 1] += 0.25
    for beliefs in (a, a.copy(), b, a, a.astype(np.float64), a[:3], a):
        np.testing.assert_array_equal(_product(beliefs), product_of_beliefs(beliefs))
    assert not np.array_equal(_product(a), _product(b))
    with pytest.raises(ValueError, match="read-only"):
        _product(a)[0] = 1.0


def test_an_acl_context_values_each_option_by_its_critic():
    from marl_attn.agents.acl_context import Context

    rng = np.random.default_rng(8)
    prior = np.array([-1.0, -2.0, 0.5])
    ctx = Context(5, prior, k_max=12, sigma0=0.1, p0=10.0, q=1e-4, r=0.5)
    for _ in range(40):
        ctx.regress(rng.random(5), {int(rng.integers(3)): -float(rng.random())})
    f = rng.random(5)
    h = ctx.mix.responsibilities(f)
    want = [c.value(h) + p for c, p in zip(ctx.q, prior, strict=True)]
    np.testing.assert_array_equal(ctx.values(f), want)
    assert len(set(want)) == 3 and ctx.mix.n > 1


@pytest.mark.parametrize("scaling", ["fixed", "count", "from_two"])
def test_a_lessons_products_are_the_acls_products_of_the_consulted_beliefs(scaling):
    """The ACL's hindsight lesson takes the seven beliefs' logs once: every attended set's
    product is still exactly :meth:`ACLAgent.product` of its rows."""
    from marl_attn.agents.acl import ACLAgent
    from marl_attn.agents.acl_products import LessonProducts

    rng = np.random.default_rng(9)
    acl = ACLAgent(prior_power=0.5, prior_scaling=scaling, seed=0)
    acl.label_counts = np.array([40.0, 7.0, 9.0, 3.0, 1.0])
    beliefs = rng.dirichlet(np.ones(5), size=7).astype(np.float32)
    beliefs[2, 4] = 0.0  # a zero: floored in the log, as the product floors it
    products = LessonProducts(acl, beliefs)
    for key in range(128):
        att = (key >> np.arange(7)) & 1 == 1
        got = products.of(att)
        np.testing.assert_array_equal(got, acl.product(beliefs[att]), err_msg=str(att))
        assert products.of(att.copy()) is got  # computed once
    assert products.of(np.zeros(7, dtype=bool)).tolist() == [0.2] * 5
    assert not np.array_equal(products.of(np.eye(7, dtype=bool)[0]), products.of(np.ones(7, bool)))
    with pytest.raises(ValueError, match="read-only"):
        products.of(np.ones(7, dtype=bool))[0] = 1.0


def test_an_input_changed_in_place_by_its_caller_is_a_new_input():
    """The learner keeps its last inputs' float64 copies, not the caller's arrays."""
    rng = np.random.default_rng(10)
    lr = BayesianPartitionLearner(4, 5, sigma0=0.1)
    for _ in range(50):
        lr.update(rng.random(4), int(rng.integers(5)), -float(rng.random()), rng.random(4), False)
    x = rng.random(4)  # float64: the caller's own array
    before, orig = lr.belief(x), x.copy()
    x[0] = 1.0 - x[0]
    after = lr.belief(x)
    np.testing.assert_array_equal(lr.belief(orig), before)  # the first input, asked again
    fresh = Forgetful(4, 5, sigma0=0.1)
    for attr in ("W", "N", "rsum"):
        getattr(fresh, attr)[:] = getattr(lr, attr)
    fresh.mix.set_state(lr.mix.state())
    np.testing.assert_array_equal(after, fresh.belief(x.copy()))
    assert not np.array_equal(before, after)
    for given in (x.astype(np.float32), x.tolist()):  # other types of the same input
        np.testing.assert_array_equal(lr.belief(given), fresh.belief(given))
    with pytest.raises(ValueError, match="input must have 4 values"):
        lr.belief(np.zeros(5))
    with pytest.raises(ValueError, match="NaN or infinite"):
        lr.belief([0.1, np.nan, 0.2, 0.3])


def test_an_lde_asked_twice_gives_equal_answers_each_its_own():
    lde = LDEAgent.for_agent("lde_mn", 4, seed=0)
    rng = np.random.default_rng(11)
    for _ in range(30):
        x = rng.random(4).astype(np.float32)
        info = {"motor_step": True, "motor_action": 1, "advisor_action": 1,
                "chosen_by": "advisor", "phase": 1}  # fmt: skip
        lde.learn(x, lde.act(x), -0.1, rng.random(4).astype(np.float32), False, False, info)
    a = lde.act(x)
    keep = {k: v.copy() for k, v in a.items()}
    a["belief"][:] = 0.0
    a["expertness"][:] = 9.0
    b = lde.act(x)
    for k in keep:
        np.testing.assert_array_equal(b[k], keep[k])
        assert b[k].dtype == np.float32 and b[k] is not a[k]
    lde.learn(x, b, -1.0, x, False, False, {**info, "motor_action": 3, "advisor_action": 3})
    assert not np.array_equal(lde.act(x)["belief"], keep["belief"])  # learned: asked afresh
