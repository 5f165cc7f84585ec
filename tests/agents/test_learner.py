"""The Bayesian partition learner: what it learns, with numbers, and its invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_attn.agents.critic import KalmanCritic
from marl_attn.agents.learner import BayesianPartitionLearner
from marl_attn.agents.mixture import Mixture

# -- what it learns --------------------------------------------------------------------------


def _bandit_action(x: np.ndarray) -> int:
    return min(2, int(3 * x[0]))  # three regions along the first coordinate


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contextual_bandit_greedy_accuracy(seed):
    rng = np.random.default_rng(seed)
    lr = BayesianPartitionLearner(2, 3, seed=seed)
    for _ in range(3000):
        x = rng.random(2)
        a = lr.act(x)
        lr.update(x, a, 0.0 if a == _bandit_action(x) else -1.0, x, True)
    test = rng.random((1000, 2))
    acc = np.mean([lr.act(x, greedy=True) == _bandit_action(x) for x in test])
    assert acc >= 0.85, f"greedy accuracy {acc:.3f} after 3000 samples ({lr.mix.n} components)"


def _rule(x: np.ndarray) -> int:
    """A fixed rule on 4-d inputs with oblique boundaries (a 5-NN clone of it scores 0.90)."""
    return int(np.argmax([x[0], x[1], 1 - x[0], 0.9 * x[2], 0.8 * x[3]]))


# Uniform 4-d inputs need wider components than the env's concentrated colour fractions.
IMITATION = {"sigma0": 0.2, "k_max": 300}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_imitation_of_a_demonstrated_rule(seed):
    rng = np.random.default_rng(seed)
    lr = BayesianPartitionLearner(4, 5, seed=seed, **IMITATION)
    for _ in range(2000):
        x = rng.random(4)
        lr.imitate(x, _rule(x))
    test = rng.random((1000, 4))
    acc = np.mean([lr.act(x, greedy=True) == _rule(x) for x in test])
    assert acc >= 0.85, f"greedy agreement {acc:.3f} after 2000 demonstrations"


def test_on_policy_td_alone_learns_nothing_from_a_demonstration():
    """Reference/learner.md round 1: the TD errors of the advisor's actions average zero."""
    rng = np.random.default_rng(0)
    lr = BayesianPartitionLearner(4, 5, seed=0, **IMITATION)
    for _ in range(2000):
        x = rng.random(4)
        lr.update(x, _rule(x), 0.0, rng.random(4), False)
    test = rng.random((1000, 4))
    acc = np.mean([lr.act(x, greedy=True) == _rule(x) for x in test])
    majority = np.bincount([_rule(x) for x in test], minlength=5).max() / len(test)
    assert acc <= majority + 0.05, f"TD-only agreement {acc:.3f}, majority class {majority:.3f}"


def test_chain_values_are_discounted_returns():
    gamma = 0.9
    lr = BayesianPartitionLearner(1, 2, seed=0, sigma0=0.02, gamma=gamma)
    xs = [np.array([k / 4]) for k in range(5)]
    for _ in range(200):
        for k in range(5):
            done = k == 4
            lr.update(xs[k], 0, 1.0 if done else 0.0, None if done else xs[k + 1], done)
    for k, x in enumerate(xs):
        want = gamma ** (4 - k)
        got = lr.value(x)
        assert abs(got - want) <= 0.05 * want, f"V(s{k}) = {got:.4f}, gamma^{4 - k} = {want:.4f}"


def _lane_episode(lr, rng, greedy: bool, train: bool, steps: int = 200) -> int:
    """A lane-keeping toy: lateral offset y and heading th; leaving |y| <= 1 fails."""
    y, th = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
    for t in range(steps):
        x = np.array([(y + 1) / 2, (th + 1) / 2])
        a = lr.act(x, greedy=greedy) if lr is not None else int(rng.integers(3))
        th = float(np.clip(th + (-0.15, 0.0, 0.15)[a] + rng.normal(0, 0.03), -1, 1))
        y = y + 0.05 * math.sin(th) + rng.normal(0, 0.005)
        fail = abs(y) > 1
        if train:
            x_next = np.array([(y + 1) / 2, (th + 1) / 2])
            lr.update(x, a, -1.0 if fail else -0.1 * abs(y), x_next, fail)
        if fail:
            return t + 1
    return steps


def test_lane_keeping_toy_survives_far_longer_than_random():
    rng = np.random.default_rng(0)
    random = np.mean([_lane_episode(None, rng, False, False) for _ in range(50)])
    lr = BayesianPartitionLearner(2, 3, seed=0, sigma0=0.08)
    for _ in range(150):
        _lane_episode(lr, rng, False, True)
    trained = np.mean([_lane_episode(lr, rng, True, False) for _ in range(50)])
    assert trained >= 2.0 * random and trained >= 150, (
        f"greedy survives {trained:.1f} steps of 200, random {random:.1f}"
    )


# -- invariants ------------------------------------------------------------------------------

unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(1, 6).flatmap(
        lambda d: st.tuples(
            st.just(d),
            st.lists(st.lists(unit, min_size=d, max_size=d), min_size=1, max_size=60),
            st.lists(st.integers(0, 4), min_size=60, max_size=60),
            st.lists(st.floats(-1e4, 0.0), min_size=60, max_size=60),
        )
    )
)
def test_beliefs_are_distributions_and_variances_positive(case):
    dim, xs, acts, rewards = case
    lr = BayesianPartitionLearner(dim, 5, seed=0, k_max=16)
    corners = [np.zeros(dim), np.ones(dim), np.full(dim, 0.5)]
    data = [np.array(x) for x in xs] * 2 + corners  # duplicates and box corners
    for i, x in enumerate(data):
        if i % 3 == 0:
            lr.imitate(x, acts[i % 60])
        else:
            lr.update(x, acts[i % 60], rewards[i % 60], data[(i + 1) % len(data)], i % 7 == 0)
        b = lr.belief(x)
        assert np.isfinite(b).all() and (b >= 0).all() and abs(b.sum() - 1) < 1e-9, b
    n = lr.mix.n
    assert (lr.mix.var[:n] > 0).all(), "a variance is not positive"
    assert np.isfinite(lr.mix.mu[:n]).all() and np.isfinite(lr.W[:n]).all()
    assert 0.0 <= lr.expertness(corners[0]) < 1.0


def test_no_nan_after_thousands_of_updates_with_extreme_rewards():
    rng = np.random.default_rng(3)
    lr = BayesianPartitionLearner(4, 5, seed=0, k_max=32)
    for t in range(3000):
        x = rng.random(4)
        if t % 50 == 0:
            x = np.round(x)  # corners
        r = float(rng.choice([0.0, -1e6, -1e-9, -10.0]))
        delta = lr.update(x, int(rng.integers(5)), r, rng.random(4), bool(rng.random() < 0.1))
        assert math.isfinite(delta)
    n = lr.mix.n
    for arr in (lr.mix.mu[:n], lr.mix.var[:n], lr.W[:n], lr.critic.w, lr.critic.P):
        assert np.isfinite(arr).all()
    assert (lr.mix.var[:n] > 0).all()
    p = lr.critic.P
    assert np.linalg.eigvalsh(0.5 * (p + p.T)).min() > -1e-6, "critic covariance not PSD"
    for x in rng.random((50, 4)):
        b = lr.belief(x)
        assert np.isfinite(b).all() and abs(b.sum() - 1) < 1e-9


def test_save_then_load_restores_behaviour_exactly(tmp_path):
    rng = np.random.default_rng(0)
    lr = BayesianPartitionLearner(3, 5, seed=7, k_max=40, tau=0.7)
    for _ in range(500):
        x = rng.random(3)
        lr.update(x, lr.act(x), -float(rng.random()), rng.random(3), False)
    path = lr.save(tmp_path / "sub" / "lde.npz")
    assert path.exists() and not list(tmp_path.glob("sub/*.tmp")), "atomic write left a temp"
    back = BayesianPartitionLearner.load(path)
    probe = rng.random((100, 3))
    for x in probe:
        assert np.array_equal(lr.belief(x), back.belief(x))
        assert lr.expertness(x) == back.expertness(x)
    # The random stream continues identically, and so does learning.
    assert [lr.act(x) for x in probe] == [back.act(x) for x in probe]
    for x in np.concatenate([probe, probe]):  # 200 updates: past the critic's symmetrising
        assert lr.update(x, 1, -0.5, x, False) == back.update(x, 1, -0.5, x, False)
    assert np.array_equal(lr.critic.P, back.critic.P) and np.array_equal(lr.W, back.W)


def test_fast_critic_matches_filterpy():
    rng = np.random.default_rng(0)
    fast = KalmanCritic(16, gamma=0.9)
    ref = KalmanCritic(16, gamma=0.9, backend="filterpy")
    for _ in range(200):
        phi, nxt = rng.random(16), rng.random(16)
        phi /= phi.sum()
        nxt /= nxt.sum()
        r = float(rng.normal())
        a, b = fast.td(phi, r, nxt), ref.td(phi, r, nxt)
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    assert np.abs(fast.w - ref.w).max() < 1e-10
    assert np.abs(fast.P - ref.P).max() < 1e-10


def test_mixture_pruning_never_starves_and_keeps_alignment():
    m = Mixture(2, k_max=20, sigma0=0.02)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.random(2)
        added, d2 = m.maybe_add(x)
        m.update(x, m.responsibilities(x, m.log_density(x, d2)))
    before = m.n
    order = m.prune(age=1.0, mass=1e9, keep=5)  # everything qualifies: keep 5
    assert m.n == 5 and before > 5, (before, m.n)
    assert sorted(order.tolist()) == list(range(before))


def test_errors_name_what_is_wrong():
    lr = BayesianPartitionLearner(3, 5)
    with pytest.raises(ValueError, match="3 values"):
        lr.belief([0.1, 0.2])
    with pytest.raises(ValueError, match="NaN"):
        lr.belief([0.1, float("nan"), 0.2])
    with pytest.raises(ValueError, match="0..4"):
        lr.imitate([0.1, 0.2, 0.3], 5)
    with pytest.raises(TypeError, match="unknown learner hyperparameters"):
        BayesianPartitionLearner(3, 5, sigma=0.1)
    with pytest.raises(ValueError, match="sigma0"):
        BayesianPartitionLearner(3, 5, sigma0=-1.0)
    lr.imitate([0.1, 0.2, 0.3], 1)
    before = lr.W.copy(), lr.mix.n, lr.updates
    with pytest.raises(ValueError, match=r"against must give one weight per action \(5\)"):
        lr.imitate([0.1, 0.2, 0.3], 1, against=[0.5, 0.5])
    assert np.array_equal(lr.W, before[0]) and (lr.mix.n, lr.updates) == before[1:]
    with pytest.raises(ValueError, match=r"a mixture over 3 numbers got an input of shape \(2,\)"):
        lr.mix.log_density(np.zeros(2))
    with pytest.raises(ValueError, match=r"h of shape \(1,\)"):
        lr.mix.update(np.zeros(3), np.ones(4))
    crit = KalmanCritic(4, mode="diagonal")
    with pytest.raises(ValueError, match=r"over 4 features got features of length 5$"):
        crit.regress(np.ones(5), 1.0)
    with pytest.raises(ValueError, match=r"length 3 and next features of length 6"):
        crit.td(np.ones(3), 1.0, np.ones(6))
    assert np.array_equal(crit.w, np.zeros(4)) and np.array_equal(crit.P, np.full(4, crit.p0))


# -- fast paths against their reference formulas ---------------------------------------------


def _dense_update(mu, var, sp, x, h, floor):
    """Mixture.update as first written: every component, whatever its responsibility."""
    sp = sp + h
    w = (h / sp)[:, None]
    d = x - mu
    var = np.maximum((1.0 - w) * (var + w * d * d), floor)
    return mu + w * d, var, sp, np.log(var).sum(axis=1)


@pytest.mark.parametrize("sigma0", [0.02, 0.001])  # 0.001: new variances below the floor
def test_mixture_update_equals_the_dense_formulas(sigma0):
    rng = np.random.default_rng(0)
    m = Mixture(3, k_max=60, sigma0=sigma0)
    for t in range(400):
        x = rng.random(3)
        added, d2 = m.maybe_add(x)
        if t % 9 == 0 and m.n < m.k_max:
            m.add(rng.random(3), sigma0 * 0.5)  # a component that this update may not touch
            d2 = m.mahalanobis2(x)
        h = m.responsibilities(x, m.log_density(x, d2))
        n = m.n
        want = _dense_update(m.mu[:n], m.var[:n], m.sp[:n], x, h, m.var_floor)
        m.update(x, h)
        for got, ref in zip((m.mu[:n], m.var[:n], m.sp[:n], m.logdet[:n]), want, strict=True):
            assert np.array_equal(got, ref)


def test_densities_and_responsibilities_equal_the_numpy_formulas():
    """The compiled distances, log densities and responsibilities against their numpy forms;
    the log densities of given distances (``log_density(x, d2)``) are the compiled ones."""
    rng = np.random.default_rng(3)
    m = Mixture(5, k_max=120, sigma0=0.08)
    for t in range(300):
        x = rng.random(5)
        _, d2 = m.maybe_add(x)
        m.update(x, m.responsibilities(x, m.log_density(x, d2)))
        if t % 10:
            continue
        p = rng.random(5)
        n = m.n
        d2_ref = ((p - m.mu[:n]) ** 2 / m.var[:n]).sum(axis=1)
        logd_ref = -0.5 * (d2_ref + m.logdet[:n] + 5 * math.log(2 * math.pi))
        lw = logd_ref + np.log(m.sp[:n])
        h_ref = np.exp(lw - lw.max()) / np.exp(lw - lw.max()).sum()
        d2, logd = m.mahalanobis2(p), m.log_density(p)
        assert np.allclose(d2, d2_ref, rtol=1e-12, atol=0)
        assert np.allclose(logd, logd_ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(m.responsibilities(p), h_ref, rtol=1e-9, atol=1e-300)
        assert math.isclose(m.responsibilities(p).sum(), 1.0, rel_tol=1e-12)
        assert np.array_equal(m.log_density(p, d2.copy()), logd)
    assert m.n > 20


def _reference_log_belief(lr, x):
    """Eq. (9) in log space with (n, A) logs and exps, as first written."""
    n = lr.mix.n
    logd = lr.mix.log_density(lr._x(x))
    W = lr.W[:n]
    m = logd[:, None] + np.log(W) - np.log(W.sum(axis=0))
    top = m.max(axis=0)
    lb = lr.log_prior() + top + np.log(np.exp(m - top).sum(axis=0))
    return lb - np.logaddexp.reduce(lb)


def test_belief_equals_the_log_space_formula_and_keeps_ties():
    rng = np.random.default_rng(1)
    lr = BayesianPartitionLearner(4, 5, seed=0, k_max=300, sigma0=0.05)
    for t in range(1500):
        x = rng.random(4)
        lr.imitate(x, int(rng.choice([0, 2, 4])))  # actions 1 and 3 keep the same evidence
        if t % 50 == 0:
            for p in rng.random((5, 4)):
                b = lr.belief(p)
                assert b[1] == b[3]
                assert np.allclose(np.log(b), _reference_log_belief(lr, p), rtol=0, atol=1e-9)
                assert lr.belief_expertness(p) == (pytest.approx(b, abs=0), lr.expertness(p))


def test_subnormal_features_count_as_zero_in_the_critic():
    rng = np.random.default_rng(2)
    a, b = KalmanCritic(16, gamma=0.9), KalmanCritic(16, gamma=0.9)
    for _ in range(100):
        phi, nxt = rng.random(16), rng.random(16)
        phi[::3] = nxt[::3] = 1e-310  # subnormal: responsibilities far from every component
        clean, clean_nxt = (np.where(v < 1e-300, 0.0, v) for v in (phi, nxt))
        assert a.td(phi, -0.5, nxt) == b.td(clean, -0.5, clean_nxt)
    assert np.array_equal(a.P, b.P) and np.array_equal(a.w, b.w)


def test_full_critic_step_equals_the_numpy_formulas():
    """The in-place BLAS rank-one update against P -= outer(k, P h) written out in numpy."""
    rng = np.random.default_rng(3)
    fast = KalmanCritic(40, gamma=0.9)
    w, P = np.zeros(40), np.eye(40) * fast.p0
    for t in range(1, 301):
        h, r = rng.random(40) * (rng.random(40) < 0.3), -float(rng.random())
        fast.td(h, r, None)
        P += fast.q * np.eye(40)
        ph = P @ h
        k = ph / (h @ ph + fast.r_var)
        w += k * (r - h @ w)
        P -= np.outer(k, ph)
        if t % 64 == 0:
            P = 0.5 * (P + P.T)
    assert np.allclose(fast.P, P, rtol=1e-12, atol=1e-15)
    assert np.allclose(fast.w, w, rtol=1e-12, atol=1e-15)


def test_diagonal_critic_step_equals_the_numpy_formulas():
    """The compiled diagonal step (kernels.diagonal_td) against its formulas in numpy, TD
    steps (phi - gamma phi', shorter than the weights) and regressions."""
    rng = np.random.default_rng(4)
    crit = KalmanCritic(50, gamma=0.9, mode="diagonal")
    w, P = np.zeros(50), np.full(50, crit.p0)
    for t in range(400):
        n = 30 + t % 20
        phi = rng.random(n) * (rng.random(n) < 0.4)
        nxt = None if t % 7 == 0 else rng.random(n)
        r = -float(rng.random())
        y, s = crit.regress(phi, r) if t % 5 == 0 else crit.td(phi, r, nxt)
        h = np.zeros(50)
        h[:n] = phi
        if nxt is not None and t % 5:
            h[:n] -= 0.9 * nxt
        P += crit.q
        ph = P * h
        s_ref = h @ ph + crit.r_var
        y_ref = r - h @ w
        w += ph / s_ref * y_ref
        P = np.maximum(P - ph / s_ref * ph, 1e-12)
        assert (y, s) == (pytest.approx(y_ref, rel=1e-12), pytest.approx(s_ref, rel=1e-12))
    assert np.allclose(crit.w, w, rtol=1e-10, atol=1e-14)
    assert np.allclose(crit.P, P, rtol=1e-12, atol=1e-15)
    assert crit.P.min() >= 1e-12 and np.isfinite(crit.w).all()


def test_lessons_change_the_association_as_the_numpy_formulas():
    """A product-aware lesson's shrink and a failure's weakening (compiled loops) give the
    numbers of their numpy forms, entry for entry: floors, clipped factors, the spread."""
    rng = np.random.default_rng(5)
    lr = BayesianPartitionLearner(4, 5, seed=0, k_max=80, sigma0=0.1)
    for t in range(300):
        x, a = rng.random(4), int(rng.integers(5))
        against = rng.random(5) * 1.5 - 0.2  # some factors clipped at 0 and at 1
        W = lr.W.copy()
        h = lr._absorb(lr._x(x), a)
        n = len(h)
        if t % 2:
            lr._associate(h, a, 1.0)
            lr._shrink(h, against)
            W[:n, a] += lr.eta * h
            g = np.clip((lr.eta * h)[None, :] * against[:, None], 0.0, 1.0)
            W[:n] = np.maximum(W[:n] * (1.0 - g.T), lr.p.eps_w)
        else:
            u = -float(rng.random()) * 3
            lr._associate(h, a, u)
            g = lr.eta * (-u) * h
            W[:n, a] = np.maximum(W[:n, a] * (1.0 - g), lr.p.eps_w)
            others = np.arange(5) != a
            W[:n, others] += (g / 4)[:, None]
        assert np.array_equal(lr.W, W), t
    assert lr.W.min() >= lr.p.eps_w
