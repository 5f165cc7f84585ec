"""The statistics of evaluations and sweeps against values computed by hand."""

from __future__ import annotations

import pytest

from marl_attn.analysis.stats import failure_rate, iqm, iqm_interval, wilson


@pytest.mark.parametrize(
    "k, n, lo, hi",
    [
        # p = 0.7: centre (0.7 + z^2/40) / (1 + z^2/20) = 0.66778, half-width 0.18675
        (14, 20, 0.48103, 0.85452),
        # no failure in 20: the upper bound z^2/n / (1 + z^2/n) = 3.8415 / 23.8415
        (0, 20, 0.0, 0.16113),
        (20, 20, 0.83887, 1.0),
        # p = 0.1: centre 0.21101, half-width 0.19314
        (1, 10, 0.01787, 0.40415),
    ],
)
def test_wilson_interval_against_hand_computed_values(k, n, lo, hi):
    got = wilson(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-5)


def test_wilson_without_episodes_is_the_whole_range_and_a_wrong_count_is_refused():
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="need 0 <= k <= n"):
        wilson(3, 2)


def test_failure_rate_holds_counts_rate_and_interval():
    f = failure_rate(3, 20)
    assert (f["failures"], f["episodes"], f["rate"]) == (3, 20, 0.15)
    # centre 0.206394, half-width 0.154025
    assert f["ci95"] == pytest.approx([0.05237, 0.36042], abs=1e-5)


@pytest.mark.parametrize(
    "values, expected",
    [
        (range(1, 11), 5.5),  # 2 cut from each end: the mean of 3 .. 8
        ([1, 2, 3, 4, 100, -50, 5, 6, 7, 8], 4.5),  # the outliers are cut: mean of 2 .. 7
        ([1, 2, 3, 10], 2.5),  # one cut from each end
        ([-0.2, None, -0.1], -0.15),  # None ignored; 3 values: int(0.75) = 0 cut
    ],
)
def test_iqm_against_hand_computed_values(values, expected):
    assert iqm(values) == pytest.approx(expected)


def test_iqm_interval_of_one_outlier_among_ten():
    # nine seeds 0 and one 1: the IQM is 0. A resample's IQM is 1/6 once it holds 3 ones
    # (P = 0.070 > 2.5%) and 2/6 with 4 (P = 0.013 < 2.5%): the interval is [0, 1/6]
    got = iqm_interval([0.0] * 9 + [1.0])
    assert got["iqm"] == 0.0 and got["n"] == 10
    assert got["ci95"] == pytest.approx([0.0, 1 / 6])
    assert iqm_interval([0.0] * 9 + [1.0]) == got, "the same seed, the same interval"


def test_iqm_interval_of_equal_values_is_a_point_and_none_without_values():
    assert iqm_interval([-0.1] * 5) == {"iqm": -0.1, "ci95": [-0.1, -0.1], "n": 5}
    assert iqm_interval([None, None]) is None


def test_iqm_interval_lies_within_the_values_and_holds_the_iqm():
    vals = [-0.1, -0.12, -0.09, -0.3, -0.11, -0.1, -0.08, -0.5, -0.1, -0.09]
    got = iqm_interval(vals)
    assert got["iqm"] == pytest.approx(iqm(vals)) == pytest.approx(-0.62 / 6)
    lo, hi = got["ci95"]
    assert min(vals) <= lo < got["iqm"] < hi <= max(vals)
