"""Aggregate performance across runs x tasks, computed by marl's C++ (the statistics behind
`marl report --aggregate`, framework/experiments/aggregate_statistics.h), on score matrices laid
out as rliable's: ``scores[n][m]`` is run n's score on task m.

    from marlcpp import aggregates
    aggregates.iqm(scores)                                   # a float
    aggregates.interval(scores, "iqm", resamples=50000)      # (estimate, low, high)
    aggregates.probability_of_improvement(x, y)              # P(X > Y), averaged over tasks
    aggregates.performance_profile(scores, taus)             # [(fraction, low, high), ...]

Point estimates follow rliable's definitions (IQM: scipy's trim_mean at 0.25 over every score;
median and mean of the per-task means; optimality gap at gamma; P(X > Y) from the Mann-Whitney U
statistic per task); intervals are percentile intervals of a stratified bootstrap whose strata
are the tasks, from marl's own seeded generator (so they differ from rliable's draw by draw).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from . import _core

__all__ = [
    "interval",
    "iqm",
    "mean",
    "median",
    "optimality_gap",
    "performance_profile",
    "probability_of_improvement",
    "probability_of_improvement_interval",
]


def _by_task(scores) -> list[list[float]]:
    matrix = np.asarray(scores, dtype=np.float64)
    if matrix.ndim == 1:
        matrix = matrix[:, None]
    if matrix.ndim != 2 or matrix.shape[0] == 0 or matrix.shape[1] == 0:
        raise ValueError(f"scores must be a non-empty (runs x tasks) matrix, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ValueError("scores must be finite (a NaN or infinite score has no rank)")
    return matrix.T.tolist()


def interval(scores, statistic: str = "iqm", *, resamples: int = 50000, confidence: float = 0.95,
             seed: int = 0, gamma: float = 1.0) -> tuple[float, float, float]:
    """(estimate, low, high) of "iqm", "median", "mean" or "optimality_gap"."""
    return _core.aggregate_estimate(statistic, _by_task(scores), resamples, confidence, seed, gamma)


def _point(statistic: str, scores, gamma: float = 1.0) -> float:
    return _core.aggregate_estimate(statistic, _by_task(scores), 0, 0.95, 0, gamma)[0]


def iqm(scores) -> float:
    return _point("iqm", scores)


def median(scores) -> float:
    return _point("median", scores)


def mean(scores) -> float:
    return _point("mean", scores)


def optimality_gap(scores, gamma: float = 1.0) -> float:
    return _point("optimality_gap", scores, gamma)


def probability_of_improvement_interval(scores_x, scores_y, *, resamples: int = 50000, confidence: float = 0.95,
                                        seed: int = 0) -> tuple[float, float, float]:
    """(P(X > Y), low, high); X and Y resampled on their own, task by task."""
    x, y = _by_task(scores_x), _by_task(scores_y)
    if len(x) != len(y):
        raise ValueError(f"scores_x holds {len(x)} tasks and scores_y {len(y)}: they must hold the same tasks")
    return _core.improvement_estimate(x, y, resamples, confidence, seed)


def probability_of_improvement(scores_x, scores_y) -> float:
    return probability_of_improvement_interval(scores_x, scores_y, resamples=0)[0]


def performance_profile(scores, taus: Sequence[float], *, resamples: int = 2000, confidence: float = 0.95,
                        seed: int = 0) -> list[tuple[float, float, float]]:
    """The fraction of all run x task scores above each tau, with its interval (resamples = 0:
    the fractions alone, the interval's ends NaN)."""
    taus = [float(t) for t in taus]
    if any(math.isnan(t) for t in taus):
        raise ValueError("taus must not hold NaN")
    return _core.profile_estimates(_by_task(scores), taus, resamples, confidence, seed)
