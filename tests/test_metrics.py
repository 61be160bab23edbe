"""The study's statistics against values computed by hand (IQM and intervals through rliable)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rliable")

from sb3_offline.experiments.metrics import (  # noqa: E402
    curve_statistics,
    iqm,
    iqm_interval,
    last_evaluations,
    reference_regret,
    reference_regret_interval,
    study_regret,
    study_regret_interval,
    summary,
)


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1.0, 9.0)[:, None]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm(np.array([[0.0], [0.0], [0.0], [100.0]])) == pytest.approx(0.0)  # the outlier is trimmed
    assert iqm(np.array([[1.0], [2.0], [3.0], [1000.0]])) == pytest.approx(2.5)  # mean of 2, 3


def test_the_interval_holds_the_iqm_and_is_reproducible():
    rng = np.random.default_rng(0)
    scores = rng.normal(10.0, 2.0, size=(10, 1))
    point, low, high = iqm_interval(scores, reps=500, seed=1)
    assert point == pytest.approx(iqm(scores)) and low < point < high
    assert iqm_interval(scores, reps=500, seed=1) == (point, low, high)
    _, low99, high99 = iqm_interval(scores, confidence=0.99, reps=500, seed=1)
    assert low99 <= low and high99 >= high  # a wider confidence, a wider interval
    _, low_many, high_many = iqm_interval(rng.normal(10.0, 2.0, size=(200, 1)), reps=500, seed=1)
    assert high_many - low_many < high - low  # more runs, a narrower interval


def test_quartiles_per_evaluation_point():
    scores = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]])
    stats = curve_statistics(scores, reps=200)
    np.testing.assert_allclose(stats["q1"], [2.5, 3.5])  # 1 + 0.75 * 2, linear interpolation
    np.testing.assert_allclose(stats["q3"], [5.5, 6.5])
    np.testing.assert_allclose(stats["iqm"], [4.0, 5.0])  # the mean of the two middle runs


def test_each_point_of_the_curve_has_its_own_interval():
    """rliable's sample-efficiency curves: one bootstrap for the curve, runs resampled at each point on its own, so a
    point's interval holds its IQM and does not move when another point's scores change."""
    scores = np.random.default_rng(3).normal(size=(6, 4))
    stats = curve_statistics(scores, reps=300, seed=2)
    assert np.all(stats["iqm_low"] < stats["iqm"]) and np.all(stats["iqm"] < stats["iqm_high"])
    np.testing.assert_allclose(stats["iqm"], [iqm(scores[:, [t]]) for t in range(4)])
    changed = scores.copy()
    changed[:, 3] *= 100.0
    other = curve_statistics(changed, reps=300, seed=2)
    for key in ("iqm", "iqm_low", "iqm_high"):
        np.testing.assert_allclose(other[key][:3], stats[key][:3])
        assert other[key][3] == pytest.approx(100.0 * stats[key][3])


def test_regrets():
    assert study_regret([1.0, 2.0, 3.0], [2.0, 4.0, 3.0]) == pytest.approx(6.0)  # (4-1) + (4-2) + (4-3)
    assert reference_regret([1.0, 2.0, 3.0], 5.0) == pytest.approx(9.0)
    scores = np.array([[0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0]])
    out = summary(scores, online_from=2, reference=4.0, reps=200)
    assert out["study_regret"] == pytest.approx(1.0)  # online points 2 and 3: (3-2) + (3-3)
    assert out["reference_regret"] == pytest.approx(3.0)  # (4-2) + (4-3)
    assert out["final_iqm"] == pytest.approx(3.0)


def test_the_regret_interval_resamples_whole_runs():
    """The regret's interval comes from rliable's bootstrap over the runs (each replicate's curves make its regret):
    runs that agree give a zero-width interval at the regret; runs that disagree give one around it, and the
    interval contains the regrets of the runs' extremes."""
    same = np.tile([0.0, 1.0, 2.0, 3.0], (4, 1))
    assert study_regret_interval(same, reps=200) == pytest.approx((6.0, 6.0, 6.0))  # (3-0) + (3-1) + (3-2) + 0
    rng = np.random.default_rng(0)
    runs = np.cumsum(rng.normal(size=(5, 30)), axis=1) + rng.normal(scale=5.0, size=(5, 1))
    regret, low, high = study_regret_interval(runs, reps=500)
    stats = curve_statistics(runs, reps=10)
    assert regret == pytest.approx(study_regret(stats["iqm"], stats["q3"]))
    assert low < regret < high
    assert summary(runs, online_from=10, reps=200)["study_regret_low"] == pytest.approx(
        study_regret_interval(runs[:, 10:], reps=200)[1])


def test_the_regret_against_a_fixed_return_has_an_interval_over_whole_runs():
    """The regret against one return for every algorithm: the sum of (reference - IQM_t), with rliable's bootstrap
    over the runs; a curve that stays flat and low does not score well by it, as it does by the study's."""
    flat_low = np.full((4, 5), -100.0)
    rising = np.tile([0.0, 50.0, 100.0, 150.0, 200.0], (4, 1))
    assert reference_regret_interval(flat_low, 200.0, reps=100) == pytest.approx((1500.0, 1500.0, 1500.0))
    assert reference_regret_interval(rising, 200.0, reps=100) == pytest.approx((500.0, 500.0, 500.0))
    assert study_regret_interval(flat_low, reps=100)[0] == 0.0 < study_regret_interval(rising, reps=100)[0]
    rng = np.random.default_rng(1)
    runs = np.cumsum(rng.normal(size=(5, 30)), axis=1) + rng.normal(scale=5.0, size=(5, 1))
    regret, low, high = reference_regret_interval(runs, 10.0, reps=500)
    assert regret == pytest.approx(reference_regret(curve_statistics(runs, reps=10)["iqm"], 10.0))
    assert low < regret < high
    out = summary(runs, online_from=10, reference=10.0, reps=200)
    assert out["reference"] == 10.0 and out["reference_regret_low"] == pytest.approx(
        reference_regret_interval(runs[:, 10:], 10.0, reps=200)[1])  # fmt: skip
    assert "reference_regret" not in summary(runs, reps=50)


def test_last_one_percent_of_the_evaluations():
    scores = np.tile(np.arange(200.0), (3, 1))
    np.testing.assert_array_equal(np.sort(last_evaluations(scores)), [198.0] * 3 + [199.0] * 3)
    assert last_evaluations(np.ones((2, 10))).shape == (2,)  # at least one point per run


def test_the_bootstrap_s_iqm_is_rliable_s_aggregate_iqm():
    """The IQM the bootstrap takes of each replicate (NumPy, for speed) is rliable's ``aggregate_iqm`` of the same
    values, for every number of runs (the trimmed count changes at multiples of 4) and with ties."""
    from rliable import metrics

    from sb3_offline.experiments.metrics import _column_iqms

    rng = np.random.default_rng(0)
    for runs in range(1, 14):
        x = rng.normal(size=(runs, 1, 5))
        x[0, 0, 0] = x[-1, 0, 0]  # a tie
        np.testing.assert_allclose(_column_iqms(x), [metrics.aggregate_iqm(x[:, :, t]) for t in range(5)], rtol=1e-12)
        flat = rng.normal(size=(runs, 3))
        assert _column_iqms(flat.reshape(-1, 1))[0] == pytest.approx(metrics.aggregate_iqm(flat), rel=1e-12)


def test_below_four_runs_the_summary_is_the_mean_and_the_range_and_from_four_the_iqm():
    from sb3_offline.experiments.metrics import summary

    rng = np.random.default_rng(0)
    three = rng.normal(size=(3, 6))
    out = summary(three)
    assert out["statistic"] == "mean" and out["runs"] == 3
    assert (out["final_iqm"], out["final_iqm_low"], out["final_iqm_high"]) == pytest.approx(
        (three[:, -1].mean(), three[:, -1].min(), three[:, -1].max()))
    np.testing.assert_allclose(out["iqm"], three.mean(axis=0))
    own = [float(np.sum(run.max() - run)) for run in three]  # each run's own regret: its best minus its curve
    assert out["study_regret"] == pytest.approx(np.mean(own)) and out["study_regret_low"] == pytest.approx(min(own))
    five = rng.normal(size=(5, 6))
    out = summary(five)
    assert out["statistic"] == "IQM"
    assert out["final_iqm"] == pytest.approx(float(np.sort(five[:, -1])[1:4].mean()))  # the middle 3 of 5
    assert out["final_iqm_low"] < out["final_iqm"] < out["final_iqm_high"]


def test_the_vectorized_score_distribution_is_rliable_s():
    from rliable import library

    from sb3_offline.experiments.metrics import _score_distribution, performance_profile

    rng = np.random.default_rng(1)
    scores, taus = rng.normal(size=(5, 3)), np.linspace(-3, 3, 41)
    np.testing.assert_array_equal(_score_distribution(scores, taus), library.score_distributions(scores, taus))
    np.random.seed(0)
    theirs, their_bands = library.create_performance_profile({"x": scores}, taus, reps=200)
    ours, bands = performance_profile(scores, taus, reps=200)
    np.testing.assert_array_equal(ours, theirs["x"])
    np.testing.assert_allclose(bands, their_bands["x"])
