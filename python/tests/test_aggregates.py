"""marl's aggregates (marlcpp.aggregates: the C++ behind `marl report --aggregate`) against the
reference implementation, rliable (Agarwal et al., NeurIPS 2021), on fixed score matrices:
point estimates equal to 1e-9, the probability of improvement equal as a point estimate, and
the intervals within a stated tolerance of rliable's (the two bootstraps draw differently)."""

from __future__ import annotations

import numpy as np
import pytest

from marlcpp import aggregates

rliable_metrics = pytest.importorskip("rliable.metrics")
rliable_library = pytest.importorskip("rliable.library")

# Matrices (runs x tasks) of the shapes a sweep gives: 10 seeds x 4 cells, 5 x 3 with ties (scores
# rounded to a tenth, as slot counts tie), 7 runs on one task, 4 x 2 with an outlier run.
_generator = np.random.default_rng(20211206)
MATRICES = {
    "10x4": _generator.normal(0.7, 0.25, size=(10, 4)),
    "5x3 ties": np.round(_generator.uniform(0.0, 1.2, size=(5, 3)), 1),
    "7x1": _generator.normal(0.3, 0.5, size=(7, 1)),
    "4x2 outlier": np.array([[0.9, 0.8], [1.0, 0.7], [0.95, 0.75], [-3.0, 0.72]]),
}

POINT_ESTIMATES = {
    "iqm": rliable_metrics.aggregate_iqm,
    "median": rliable_metrics.aggregate_median,
    "mean": rliable_metrics.aggregate_mean,
    "optimality_gap": rliable_metrics.aggregate_optimality_gap,
}

# Percentile intervals from two bootstraps of R resamples each differ by their Monte Carlo error;
# at R = 20000 an end is expected within about 2% of the interval's width of the other's. The
# tolerance: 6% of rliable's width, or 0.005 where the interval is narrower than 0.08.
RESAMPLES = 20000


def _tolerance(low: float, high: float) -> float:
    return max(0.06 * (high - low), 0.005)


@pytest.mark.parametrize("name", sorted(MATRICES))
@pytest.mark.parametrize("statistic", sorted(POINT_ESTIMATES))
def test_point_estimates_equal_rliable(name, statistic):
    scores = MATRICES[name]
    expected = float(POINT_ESTIMATES[statistic](scores))
    assert aggregates.interval(scores, statistic, resamples=0)[0] == pytest.approx(expected, abs=1e-9, rel=1e-9)


@pytest.mark.parametrize("statistic", sorted(POINT_ESTIMATES))
def test_intervals_are_within_tolerance_of_rliable(statistic):
    scores = MATRICES["10x4"]
    function = POINT_ESTIMATES[statistic]
    _, intervals = rliable_library.get_interval_estimates(
        {"m": scores}, lambda s: np.array([function(s)]), reps=RESAMPLES, random_state=np.random.RandomState(3))
    low, high = (float(v) for v in intervals["m"][:, 0])
    estimate, our_low, our_high = aggregates.interval(scores, statistic, resamples=RESAMPLES, seed=3)
    assert our_low <= estimate <= our_high
    assert our_low == pytest.approx(low, abs=_tolerance(low, high))
    assert our_high == pytest.approx(high, abs=_tolerance(low, high))


def test_probability_of_improvement_equals_rliable():
    for x_name in MATRICES:
        for y_name in MATRICES:
            x, y = MATRICES[x_name], MATRICES[y_name]
            if x.shape[1] != y.shape[1]:
                continue
            expected = float(rliable_metrics.probability_of_improvement(x, y))
            assert aggregates.probability_of_improvement(x, y) == pytest.approx(expected, abs=1e-12), (x_name, y_name)
    # Methods of other run counts on the same tasks, with ties between them.
    x = np.round(MATRICES["10x4"], 1)
    y = np.round(_generator.normal(0.6, 0.3, size=(6, 4)), 1)
    assert aggregates.probability_of_improvement(x, y) == pytest.approx(
        float(rliable_metrics.probability_of_improvement(x, y)), abs=1e-12)


def test_probability_of_improvement_interval_is_within_tolerance_of_rliable():
    x = MATRICES["10x4"]
    y = x - 0.1 + _generator.normal(0.0, 0.2, size=x.shape)
    _, intervals = rliable_library.get_interval_estimates(
        {"x,y": [x, y]}, lambda a, b: np.array([rliable_metrics.probability_of_improvement(a, b)]), reps=RESAMPLES // 4,
        random_state=np.random.RandomState(5))
    low, high = (float(v) for v in intervals["x,y"][:, 0])
    estimate, our_low, our_high = aggregates.probability_of_improvement_interval(x, y, resamples=RESAMPLES // 4, seed=5)
    assert estimate == pytest.approx(float(rliable_metrics.probability_of_improvement(x, y)), abs=1e-12)
    assert our_low == pytest.approx(low, abs=_tolerance(low, high) * 2)  # half the resamples: twice the error
    assert our_high == pytest.approx(high, abs=_tolerance(low, high) * 2)


def test_performance_profile_equals_rliable():
    scores = MATRICES["5x3 ties"]
    taus = np.linspace(-0.1, 1.3, 29)  # through the tied values, where > and >= differ
    profiles, intervals = rliable_library.create_performance_profile({"m": scores}, taus, reps=2000)
    ours = aggregates.performance_profile(scores, taus, resamples=2000, seed=1)
    for k, tau in enumerate(taus):
        fraction, low, high = ours[k]
        assert fraction == pytest.approx(float(profiles["m"][k]), abs=1e-12), tau
        reference_low, reference_high = float(intervals["m"][0][k]), float(intervals["m"][1][k])
        # Fractions of 15 scores: the ends move in steps of 1/15 between bootstraps.
        assert low == pytest.approx(reference_low, abs=1.0 / 15 + 1e-9), tau
        assert high == pytest.approx(reference_high, abs=1.0 / 15 + 1e-9), tau


def test_bad_score_matrices_are_refused_by_name():
    with pytest.raises(ValueError, match="non-empty"):
        aggregates.iqm(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="finite"):
        aggregates.iqm([[1.0, float("nan")]])
    with pytest.raises(ValueError, match="same tasks"):
        aggregates.probability_of_improvement(np.ones((3, 2)), np.ones((3, 1)))
    with pytest.raises(ValueError, match="none of iqm, median, mean, optimality_gap"):
        aggregates.interval(np.ones((3, 2)), "average")
