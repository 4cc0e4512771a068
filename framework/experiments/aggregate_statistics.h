#pragma once
// Aggregate performance across runs x tasks, as Agarwal et al. (NeurIPS 2021, "Deep RL at the
// edge of the statistical precipice") define it and the rliable library computes it: the
// interquartile mean, median, mean and optimality gap of normalised scores, the probability of
// improvement between two methods, score distributions (performance profiles), each with a
// stratified bootstrap interval whose strata are the tasks. Pure functions on plain data; what
// a score is (normalisation, which metric) is aggregate_report.h's.
//
// Where a definition has a choice, rliable's is taken, so that python/tests/test_aggregates.py
// can check the point estimates against rliable to 1e-9:
//   - IQM: scipy.stats.trim_mean(all scores, 0.25): floor(n / 4) scores cut at each end;
//   - median and mean: of the per-task means over runs;
//   - optimality gap: gamma - mean(min(score, gamma)) over all scores;
//   - P(X > Y): per task the Mann-Whitney U statistic of X over Y divided by n_x n_y (a tie
//     counts 1/2), averaged over tasks;
//   - intervals: percentile bootstrap, linear interpolation between order statistics (numpy's
//     percentile, as the arch package rliable builds on).

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "framework/core/rng.h"

namespace marl {

// One method's scores: by_task[m][n] is run n's score on task m. Tasks may hold different
// numbers of runs (rliable's matrix is the case where they all hold the same).
struct TaskScores {
  std::vector<std::vector<double>> by_task;

  std::size_t task_count() const { return by_task.size(); }
  std::size_t score_count() const;
  std::vector<double> all() const;  // every score, task by task
};

// scipy.stats.trim_mean(values, 0.25): the mean of what is left when floor(n / 4) values are cut
// from each end of the sorted values. NaN for no values.
double interquartile_mean(std::vector<double> values);

double aggregate_iqm(const TaskScores& scores);
double aggregate_mean(const TaskScores& scores);    // mean over tasks of each task's mean over runs
double aggregate_median(const TaskScores& scores);  // median over tasks of each task's mean over runs
double aggregate_optimality_gap(const TaskScores& scores, double gamma = 1.0);

// P(X > Y): the mean over tasks of the probability that a run of X scores above a run of Y on
// that task (ties count 1/2). x and y must hold the same tasks.
double probability_of_improvement(const TaskScores& x, const TaskScores& y);

// The fraction of all run x task scores above tau (rliable's score distribution, the curve of a
// performance profile).
double score_distribution(const TaskScores& scores, double tau);

// numpy.percentile(sorted, 100 q) with linear interpolation: `sorted` ascending, q in [0, 1].
double percentile_of_sorted(const std::vector<double>& sorted, double q);

// A stratified bootstrap resample: every task's runs drawn with replacement from that task's own
// runs (as many as it has), so that tasks never mix.
TaskScores stratified_resample(const TaskScores& scores, Rng& rng);

struct BootstrapSettings {
  int resamples = 50000;     // rliable's default for interval estimates
  double confidence = 0.95;  // coverage of each interval
  std::uint64_t seed = 0;    // the resamples' stream (derive a stream per method and statistic)
};

struct IntervalEstimate {
  double estimate = 0.0;  // the statistic of the scores themselves
  double low = 0.0, high = 0.0;
};

// A statistic of one method's scores that gives one or more values (a performance profile gives
// one per tau).
using ScoreStatistic = std::function<std::vector<double>(const TaskScores&)>;
// A statistic of two methods' scores (the probability of improvement).
using PairStatistic = std::function<std::vector<double>(const TaskScores&, const TaskScores&)>;

// Percentile intervals of each value of `statistic` over `settings.resamples` stratified
// resamples of `scores`.
std::vector<IntervalEstimate> stratified_bootstrap(const TaskScores& scores, const ScoreStatistic& statistic,
                                                   const BootstrapSettings& settings);
// The same for two methods, each resampled on its own (rliable's StratifiedIndependentBootstrap).
std::vector<IntervalEstimate> stratified_bootstrap(const TaskScores& x, const TaskScores& y,
                                                   const PairStatistic& statistic, const BootstrapSettings& settings);

// A seed for the stream of one estimate, from the settings' seed and the estimate's name (FNV-1a),
// so that an interval does not change when another method or statistic joins the report.
std::uint64_t bootstrap_stream_seed(std::uint64_t seed, const std::string& name);

}  // namespace marl
